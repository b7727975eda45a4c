// API tokens: stored as sha256 hashes (store table `tokens`) or listed in a
// --tokens file; compared in constant time; never logged.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "olivia/server/http_types.hpp"

namespace olivia::store {
class Database;
}

namespace olivia::server {

struct TokenIdentity {
  Role role = Role::kNone;
  std::string name;
};

std::string sha256_hex(const std::string& bytes);
// Constant-time equality of two equal-length strings (false when lengths differ).
bool constant_time_equal(const std::string& a, const std::string& b);
// A new random token: "olv_" + 40 hex digits from the OS's random source.
std::string generate_token();

// Token names: 1 to 64 of letters, digits and - _ . @ (checked by every writer: the
// API and `oliviad token`). Throws Error(kInvalidArgument) naming the problem.
void check_token_name(const std::string& name);

class TokenAuth {
 public:
  // How often the live token set is re-read from the store, so a token created or
  // revoked by another process (`oliviad token revoke`) takes effect within this.
  static constexpr std::chrono::milliseconds kRefresh{1000};

  // Loads tokens from the store and, if given, the file ("role name token" lines, #
  // comments). The mode is decided here, once: tokens required when any token exists
  // now; otherwise open (loopback development), for the life of the process. Creating
  // or revoking tokens later never switches it.
  TokenAuth(store::Database* db, const std::string& tokens_file);
  void reload();         // re-reads the store's tokens now (after an API create/revoke)
  bool enabled() const { return required_; }  // fixed at construction
  // Authorization header value -> identity, or nullopt when the token is unknown or
  // revoked. Re-reads the store when the last read is older than kRefresh.
  std::optional<TokenIdentity> authenticate(const std::string& authorization);

  // The API's revoke: refuses (kConflict) to revoke the last live admin token, which
  // would leave nobody able to administer the daemon; kNotFound when no live token has
  // the name. Takes effect in this process at once.
  void revoke_via_api(const std::string& name, const std::string& actor);

  // Store-level management used by `oliviad token ...` and the admin API; each writes
  // one audit entry (actor, and "via": "cli" or "api").
  static std::string create(store::Database& db, Role role, const std::string& name,
                            const std::string& actor = "local", const std::string& via = "cli");
  static bool revoke(store::Database& db, const std::string& name, const std::string& actor = "local",
                     const std::string& via = "cli");

 private:
  struct Entry {
    std::string hash;  // hex sha256
    TokenIdentity who;
  };
  void maybe_refresh();
  store::Database* db_;
  bool required_ = false;
  std::vector<Entry> file_entries_;
  mutable std::mutex mu_;  // guards entries_
  std::vector<Entry> entries_;
  std::mutex refresh_mu_;  // one refresh at a time; the others use the current set
  std::atomic<std::int64_t> loaded_at_ms_{0};
};

}  // namespace olivia::server
