#include "olivia/server/auth.hpp"

#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <openssl/rand.h>

#include <fstream>
#include <sstream>

#include "olivia/store/database.hpp"

namespace olivia::server {

std::string sha256_hex(const std::string& bytes) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  EVP_Digest(bytes.data(), bytes.size(), md, &len, EVP_sha256(), nullptr);
  static const char* hex = "0123456789abcdef";
  std::string out;
  out.reserve(len * 2);
  for (unsigned i = 0; i < len; ++i) {
    out.push_back(hex[md[i] >> 4]);
    out.push_back(hex[md[i] & 15]);
  }
  return out;
}

bool constant_time_equal(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) return false;
  return CRYPTO_memcmp(a.data(), b.data(), a.size()) == 0;
}

std::string generate_token() {
  unsigned char raw[20];
  if (RAND_bytes(raw, sizeof raw) != 1) {
    throw Error(ErrorKind::kInternal, "no random source for tokens");
  }
  static const char* hex = "0123456789abcdef";
  std::string t = "olv_";
  for (unsigned char c : raw) {
    t.push_back(hex[c >> 4]);
    t.push_back(hex[c & 15]);
  }
  return t;
}

TokenAuth::TokenAuth(store::Database* db, const std::string& tokens_file) : db_(db) {
  if (!tokens_file.empty()) {
    std::ifstream in(tokens_file);
    if (!in) throw Error(ErrorKind::kInvalidArgument, "--tokens: cannot read " + tokens_file);
    std::string line;
    int n = 0;
    while (std::getline(in, line)) {
      ++n;
      if (line.empty() || line[0] == '#') continue;
      std::istringstream ls(line);
      std::string role, name, token;
      ls >> role >> name >> token;
      auto r = role_from_name(role);
      if (!r || name.empty() || token.size() < 16) {
        throw Error(ErrorKind::kInvalidArgument,
                    "--tokens: line " + std::to_string(n) +
                        ": expected 'robot|operator|admin NAME TOKEN' with a token of 16+ characters");
      }
      file_entries_.push_back({sha256_hex(token), {*r, name}});
    }
  }
  reload();
}

void TokenAuth::reload() {
  std::vector<Entry> all = file_entries_;
  if (db_) {
    db_->read([&](store::Connection& c) {
      auto st = c.prepare("SELECT hash, role, name FROM tokens WHERE revoked_at IS NULL");
      while (st.step()) {
        all.push_back({st.col_text(0), {role_from_name(st.col_text(1)).value_or(Role::kNone), st.col_text(2)}});
      }
    });
  }
  std::lock_guard lock(mu_);
  entries_ = std::move(all);
}

bool TokenAuth::enabled() const {
  std::lock_guard lock(mu_);
  return !entries_.empty();
}

std::optional<TokenIdentity> TokenAuth::authenticate(const std::string& authorization) const {
  static const std::string kBearer = "Bearer ";
  if (authorization.size() <= kBearer.size() || authorization.compare(0, kBearer.size(), kBearer) != 0) {
    return std::nullopt;
  }
  const std::string presented = sha256_hex(authorization.substr(kBearer.size()));
  std::lock_guard lock(mu_);
  std::optional<TokenIdentity> found;
  // Compare against every entry, whatever matches, so timing does not depend on position.
  for (const auto& e : entries_) {
    if (constant_time_equal(e.hash, presented) && !found) found = e.who;
  }
  return found;
}

std::string TokenAuth::create(store::Database& db, Role role, const std::string& name) {
  if (role == Role::kNone) throw Error(ErrorKind::kInvalidArgument, "role must be robot, operator or admin");
  if (name.empty() || name.size() > 64) throw Error(ErrorKind::kInvalidArgument, "name must be 1 to 64 characters");
  std::string token = generate_token();
  db.write([&](store::Connection& c) {
    auto exists = c.prepare("SELECT 1 FROM tokens WHERE name = ?1 AND revoked_at IS NULL");
    exists.bind(1, name);
    if (exists.step()) throw Error(ErrorKind::kConflict, "a token named '" + name + "' exists");
    c.prepare("DELETE FROM tokens WHERE name = ?1").bind(1, name).run();
    c.prepare("INSERT INTO tokens(name, role, hash) VALUES (?1, ?2, ?3)")
        .bind(1, name)
        .bind(2, role_name(role))
        .bind(3, sha256_hex(token))
        .run();
    c.prepare("INSERT INTO audit_log(actor, action, subject, detail) VALUES ('local', 'token.create', ?1, ?2)")
        .bind(1, "token:" + name)
        .bind(2, nlohmann::json{{"role", role_name(role)}}.dump())
        .run();
  });
  return token;
}

bool TokenAuth::revoke(store::Database& db, const std::string& name) {
  return db.write([&](store::Connection& c) {
    c.prepare("UPDATE tokens SET revoked_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now') "
              "WHERE name = ?1 AND revoked_at IS NULL")
        .bind(1, name)
        .run();
    bool changed = c.changes() > 0;
    if (changed) {
      c.prepare("INSERT INTO audit_log(actor, action, subject) VALUES ('local', 'token.revoke', ?1)")
          .bind(1, "token:" + name)
          .run();
    }
    return changed;
  });
}

}  // namespace olivia::server
