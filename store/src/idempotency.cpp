// Table `idempotency_keys`.
#include "olivia/store/idempotency.hpp"

#include "sql.hpp"

namespace olivia::store {

void expire_idempotency_keys(Writer& w, double before) {
  sql(w).prepare("DELETE FROM idempotency_keys WHERE created_at < ?1").bind(1, before).run();
}

std::optional<IdempotencyRecord> find_idempotency_key(Reader& r, const std::string& principal,
                                                      const std::string& key) {
  auto st = sql(r).prepare(
      "SELECT fingerprint, status, content_type, headers, body, created_at FROM idempotency_keys "
      "WHERE principal = ?1 AND key = ?2");
  st.bind(1, principal).bind(2, key);
  if (!st.step()) return std::nullopt;
  IdempotencyRecord rec;
  rec.fingerprint = st.col_text(0);
  rec.status = static_cast<int>(st.col_int(1));
  rec.content_type = st.col_is_null(2) ? "" : st.col_text(2);
  rec.headers_json = st.col_is_null(3) ? "" : st.col_text(3);
  rec.body = st.col_is_null(4) ? "" : st.col_blob(4);
  rec.created_at = st.col_double(5);
  return rec;
}

void reserve_idempotency_key(Writer& w, const std::string& principal, const std::string& key,
                             const std::string& fingerprint, double now, int keep_per_principal) {
  Connection& c = sql(w);
  c.prepare(
       "INSERT OR REPLACE INTO idempotency_keys(principal, key, fingerprint, status, created_at) "
       "VALUES (?1, ?2, ?3, 0, ?4)")
      .bind(1, principal)
      .bind(2, key)
      .bind(3, fingerprint)
      .bind(4, now)
      .run();
  c.prepare(
       "DELETE FROM idempotency_keys WHERE principal = ?1 AND rowid IN (SELECT rowid FROM "
       "idempotency_keys "
       "WHERE principal = ?1 ORDER BY created_at DESC, rowid DESC LIMIT -1 OFFSET ?2)")
      .bind(1, principal)
      .bind(2, keep_per_principal)
      .run();
}

void release_idempotency_key(Writer& w, const std::string& principal, const std::string& key) {
  sql(w)
      .prepare("DELETE FROM idempotency_keys WHERE principal = ?1 AND key = ?2 AND status = 0")
      .bind(1, principal)
      .bind(2, key)
      .run();
}

void record_idempotent_answer(Writer& w, const std::string& principal, const std::string& key,
                              int status, const std::string& content_type,
                              const std::string& headers_json, const std::string& body) {
  sql(w)
      .prepare(
          "UPDATE idempotency_keys SET status = ?3, content_type = ?4, headers = ?5, body = ?6 "
          "WHERE principal = ?1 AND key = ?2")
      .bind(1, principal)
      .bind(2, key)
      .bind(3, status)
      .bind(4, content_type)
      .bind(5, headers_json)
      .bind_blob(6, body.data(), body.size())
      .run();
}

int forget_reservations(Writer& w) {
  Connection& c = sql(w);
  c.exec("DELETE FROM idempotency_keys WHERE status = 0");
  return c.changes();
}

}  // namespace olivia::store
