// Table `tokens`: API tokens. Only the sha256 of a token is stored. Roles are the
// strings robot, operator, admin (the table's CHECK); names are validated by the
// server before they get here.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "olivia/store/database.hpp"

namespace olivia::store {

struct TokenRecord {
  std::int64_t id = 0;
  std::string name, role, hash, created_at;
  std::optional<std::string> revoked_at;
};
// kConflict when a live token has this name; a revoked one of that name is replaced.
void insert_token(Writer& w, const std::string& name, const std::string& role,
                  const std::string& hash);
bool revoke_token(Writer& w, const std::string& name);  // false when no live token has it
std::optional<TokenRecord> live_token(Reader& r, const std::string& name);
std::vector<TokenRecord> list_tokens(Reader& r, bool live_only);

}  // namespace olivia::store
