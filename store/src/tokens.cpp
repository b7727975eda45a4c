// API tokens (table `tokens`): the only SQL that touches it.
#include "olivia/store/tokens.hpp"

#include "sql.hpp"

namespace olivia::store {

namespace {
TokenRecord token_row(Statement& st) {
  TokenRecord t;
  t.id = st.col_int(0);
  t.name = st.col_text(1);
  t.role = st.col_text(2);
  t.hash = st.col_text(3);
  t.created_at = st.col_text(4);
  if (!st.col_is_null(5)) t.revoked_at = st.col_text(5);
  return t;
}
constexpr const char* kColumns = "SELECT id, name, role, hash, created_at, revoked_at FROM tokens";
}  // namespace

void insert_token(Writer& w, const std::string& name, const std::string& role,
                  const std::string& hash) {
  if (live_token(w, name))
    throw StoreError(ErrorKind::kConflict, "a token named '" + name + "' exists");
  Connection& c = sql(w);
  c.prepare("DELETE FROM tokens WHERE name = ?1").bind(1, name).run();
  c.prepare("INSERT INTO tokens(name, role, hash) VALUES (?1, ?2, ?3)")
      .bind(1, name)
      .bind(2, role)
      .bind(3, hash)
      .run();
}

bool revoke_token(Writer& w, const std::string& name) {
  Connection& c = sql(w);
  c.prepare(
       "UPDATE tokens SET revoked_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now') "
       "WHERE name = ?1 AND revoked_at IS NULL")
      .bind(1, name)
      .run();
  return c.changes() > 0;
}

std::optional<TokenRecord> live_token(Reader& r, const std::string& name) {
  auto st = sql(r).prepare(std::string(kColumns) + " WHERE name = ?1 AND revoked_at IS NULL");
  st.bind(1, name);
  return first_row(st, token_row);
}

std::vector<TokenRecord> list_tokens(Reader& r, bool live_only) {
  auto st = sql(r).prepare(std::string(kColumns) + (live_only ? " WHERE revoked_at IS NULL" : "") +
                           " ORDER BY id");
  return all_rows(st, token_row);
}

}  // namespace olivia::store
