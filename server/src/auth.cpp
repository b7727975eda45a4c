#include "olivia/server/auth.hpp"

#include <openssl/crypto.h>
#include <openssl/rand.h>

#include <algorithm>
#include <cctype>
#include <fstream>
#include <sstream>

#include "olivia/base/sha256.hpp"
#include "olivia/store/database.hpp"
#include "olivia/store/audit.hpp"
#include "olivia/store/tokens.hpp"

namespace olivia::server {

std::string sha256_hex(const std::string& bytes) { return olivia::sha256_hex(bytes); }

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

namespace {
// Why `token` is a placeholder from an example or a template (docker/k8s/secret.yaml
// ships "olv_REPLACE_WITH_openssl_rand_hex_32_00000000"), or "" for a plausible token. A
// token from `openssl rand -hex 32` or `head -c 32 /dev/urandom | base64` never contains
// these words, and a run of 8 equal characters comes up in about one hex token in five
// million.
std::string placeholder_reason(const std::string& token) {
  std::string low = token;
  std::transform(low.begin(), low.end(), low.begin(),
                 [](unsigned char ch) { return static_cast<char>(std::tolower(ch)); });
  for (const char* word : {"change", "replace", "example", "placeholder"}) {
    if (low.find(word) != std::string::npos) return std::string("contains \"") + word + "\"";
  }
  for (std::size_t i = 0, run = 1; i + 1 < low.size(); ++i) {
    run = low[i + 1] == low[i] ? run + 1 : 1;
    if (run >= 8) return "has 8 or more equal characters in a row";
  }
  return "";
}
}  // namespace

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
      if (const auto why = placeholder_reason(token); !why.empty()) {
        throw Error(ErrorKind::kInvalidArgument,
                    "--tokens: line " + std::to_string(n) + ": the token of '" + name.substr(0, 64) +
                        "' is a placeholder (it " + why + "); generate one, e.g. `openssl rand -hex 32` " +
                        "(docker/README.md, \"Tokens\")");
      }
      file_entries_.push_back({sha256_hex(token), {*r, name}});
    }
  }
  reload();
  std::lock_guard lock(mu_);
  required_ = !entries_.empty();
}

namespace {
std::int64_t now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}
}  // namespace

void check_token_name(const std::string& name) {
  if (name.empty() || name.size() > 64) throw Error(ErrorKind::kInvalidArgument, "name: 1 to 64 characters");
  for (char ch : name) {
    if (!(std::isalnum(static_cast<unsigned char>(ch)) || ch == '-' || ch == '_' || ch == '.' || ch == '@')) {
      throw Error(ErrorKind::kInvalidArgument, "name: letters, digits and - _ . @ only");
    }
  }
}

void TokenAuth::reload() {
  std::vector<Entry> all = file_entries_;
  if (db_) {
    const auto rows = db_->read([](store::Reader& c) { return store::list_tokens(c, true); });
    for (const auto& t : rows) all.push_back({t.hash, {role_from_name(t.role).value_or(Role::kNone), t.name}});
  }
  loaded_at_ms_ = now_ms();
  std::lock_guard lock(mu_);
  entries_ = std::move(all);
}

void TokenAuth::maybe_refresh() {
  if (!db_ || now_ms() - loaded_at_ms_.load() < kRefresh.count()) return;
  std::unique_lock lock(refresh_mu_, std::try_to_lock);
  if (!lock.owns_lock() || now_ms() - loaded_at_ms_.load() < kRefresh.count()) return;
  try {
    reload();
  } catch (const std::exception&) {
    // The store is busy or failing: keep the current set and try again next request.
  }
}

std::optional<TokenIdentity> TokenAuth::authenticate(const std::string& authorization) {
  static const std::string kBearer = "Bearer ";
  if (authorization.size() <= kBearer.size() || authorization.compare(0, kBearer.size(), kBearer) != 0) {
    return std::nullopt;
  }
  maybe_refresh();
  const std::string presented = sha256_hex(authorization.substr(kBearer.size()));
  std::lock_guard lock(mu_);
  std::optional<TokenIdentity> found;
  // Compare against every entry, whatever matches, so timing does not depend on position.
  for (const auto& e : entries_) {
    if (constant_time_equal(e.hash, presented) && !found) found = e.who;
  }
  return found;
}

void TokenAuth::revoke_via_api(const std::string& name, const std::string& actor) {
  if (!db_) throw Error(ErrorKind::kNotFound, "name: no live token named '" + name.substr(0, 64) + "'");
  const bool file_admin = std::any_of(file_entries_.begin(), file_entries_.end(),
                                      [](const Entry& e) { return e.who.role == Role::kAdmin; });
  db_->write([&](store::Writer& c) {
    const auto t = store::live_token(c, name);
    if (!t) throw Error(ErrorKind::kNotFound, "name: no live token named '" + name.substr(0, 64) + "'");
    if (t->role == "admin" && !file_admin) {
      const auto live = store::list_tokens(c, true);
      const auto admins = std::count_if(live.begin(), live.end(), [](const auto& r) { return r.role == "admin"; });
      if (admins <= 1) {
        throw Error(ErrorKind::kConflict,
                    "name: '" + name + "' is the last admin token; create another admin token first "
                    "(or revoke it on the host with `oliviad token revoke`)");
      }
    }
    store::revoke_token(c, name);
    store::audit(c, actor, "token.revoke", "token:" + name, {{"via", "api"}});
  });
  reload();
}

std::string TokenAuth::create(store::Database& db, Role role, const std::string& name, const std::string& actor,
                              const std::string& via) {
  if (role == Role::kNone) throw Error(ErrorKind::kInvalidArgument, "role: expected robot, operator or admin");
  check_token_name(name);
  std::string token = generate_token();
  db.write([&](store::Writer& c) {
    store::insert_token(c, name, role_name(role), sha256_hex(token));
    store::audit(c, actor, "token.create", "token:" + name, {{"role", role_name(role)}, {"via", via}});
  });
  return token;
}

bool TokenAuth::revoke(store::Database& db, const std::string& name, const std::string& actor,
                       const std::string& via) {
  return db.write([&](store::Writer& c) {
    const bool changed = store::revoke_token(c, name);
    if (changed) store::audit(c, actor, "token.revoke", "token:" + name, {{"via", via}});
    return changed;
  });
}

}  // namespace olivia::server
