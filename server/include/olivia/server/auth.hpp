// API tokens: stored as sha256 hashes (store table `tokens`) or listed in a
// --tokens file; compared in constant time; never logged.
#pragma once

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

class TokenAuth {
 public:
  // Loads tokens from the store and, if given, the file ("role name token" lines, # comments).
  TokenAuth(store::Database* db, const std::string& tokens_file);
  void reload();  // re-reads the store's tokens (after token create/revoke)
  bool enabled() const;  // false when no token exists at all: local development mode
  // Authorization header value -> identity, or nullopt when the token is unknown.
  std::optional<TokenIdentity> authenticate(const std::string& authorization) const;

  // Store-level management used by `oliviad token ...` and the admin API.
  static std::string create(store::Database& db, Role role, const std::string& name);
  static bool revoke(store::Database& db, const std::string& name);

 private:
  struct Entry {
    std::string hash;  // hex sha256
    TokenIdentity who;
  };
  store::Database* db_;
  std::vector<Entry> file_entries_;
  mutable std::mutex mu_;
  std::vector<Entry> entries_;
};

}  // namespace olivia::server
