// Table `audit_log`.
#include "olivia/store/audit.hpp"

#include "sql.hpp"

namespace olivia::store {

void audit(Writer& w, const std::string& actor, const std::string& action,
           const std::string& subject, const nlohmann::json& detail) {
  sql(w)
      .prepare("INSERT INTO audit_log(actor, action, subject, detail) VALUES (?1, ?2, ?3, ?4)")
      .bind(1, actor)
      .bind(2, action)
      .bind(3, subject)
      .bind(4, detail.dump())
      .run();
}

std::vector<AuditEntry> list_audit(Reader& r, const Page& p) {
  auto st = sql(r).prepare(
      "SELECT id, at, actor, action, subject, detail FROM audit_log WHERE id > ?1 ORDER BY id "
      "LIMIT ?2");
  bind_page(st, 1, p);
  std::vector<AuditEntry> out;
  while (st.step()) {
    out.push_back({st.col_int(0), st.col_text(1), st.col_text(2), st.col_text(3), st.col_text(4),
                   nlohmann::json::parse(st.col_text(5), nullptr, false)});
  }
  return out;
}

std::int64_t last_audit_id(Reader& r) {
  auto st = sql(r).prepare("SELECT COALESCE(MAX(id), 0) FROM audit_log");
  return st.step() ? st.col_int(0) : 0;
}

}  // namespace olivia::store
