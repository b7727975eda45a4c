// Table `models`.
#include "olivia/store/models.hpp"

#include <algorithm>
#include <cstdio>

#include "sql.hpp"

namespace olivia::store {

// ---- models ---------------------------------------------------------------------

nlohmann::json ModelRecord::to_json() const {
  return {{"version", version},
          {"parent", parent ? nlohmann::json(*parent) : nlohmann::json()},
          {"active", active},
          {"card", card},
          {"metrics", card.value("metrics", nlohmann::json::object())},
          {"created_at", created_at}};
}

namespace {
const char* kModelCols = "version, dir, parent, card, active, created_at";
ModelRecord model_from(const Statement& st) {
  ModelRecord m;
  m.version = st.col_text(0);
  m.dir = st.col_text(1);
  m.parent = st.col_opt_text(2);
  m.card = parse_json_or_empty(st.col_text(3));
  m.active = st.col_int(4) != 0;
  m.created_at = st.col_text(5);
  return m;
}
}  // namespace

void insert_model(Writer& w, const ModelRecord& m) {
  if (get_model(w, m.version))
    throw StoreError(ErrorKind::kConflict, "model version " + m.version + " exists");
  std::optional<std::string> parent = m.parent;
  if (parent && !get_model(w, *parent))
    parent.reset();  // a parent outside the store (the bundled default)
  sql(w)
      .prepare("INSERT INTO models(version, dir, parent, card, active) VALUES (?1, ?2, ?3, ?4, 0)")
      .bind(1, m.version)
      .bind(2, m.dir)
      .bind(3, parent)
      .bind(4, m.card.dump())
      .run();
  if (m.active) set_active_model(w, m.version);
}

std::optional<ModelRecord> get_model(Reader& r, const std::string& version) {
  auto st = sql(r).prepare(std::string("SELECT ") + kModelCols + " FROM models WHERE version = ?1");
  st.bind(1, version);
  return first_row(st, model_from);
}

std::vector<ModelRecord> list_models(Reader& r) {
  auto st = sql(r).prepare(std::string("SELECT ") + kModelCols + " FROM models ORDER BY version");
  return all_rows(st, model_from);
}

std::optional<ModelRecord> active_model(Reader& r) {
  auto st = sql(r).prepare(std::string("SELECT ") + kModelCols + " FROM models WHERE active = 1");
  return first_row(st, model_from);
}

void set_active_model(Writer& w, const std::string& version) {
  if (!get_model(w, version))
    throw StoreError(ErrorKind::kNotFound, "model version " + version + " does not exist");
  Connection& c = sql(w);
  c.exec("UPDATE models SET active = 0 WHERE active = 1");
  c.prepare("UPDATE models SET active = 1 WHERE version = ?1").bind(1, version).run();
}

std::string next_model_version(Reader& r) {
  int best = 0;
  auto st = sql(r).prepare("SELECT version FROM models");
  while (st.step()) {
    const auto v = st.col_text(0);
    int n = 0;
    if (v.size() > 1 && v[0] == 'v' && std::sscanf(v.c_str() + 1, "%d", &n) == 1)
      best = std::max(best, n);
  }
  char buf[16];
  std::snprintf(buf, sizeof buf, "v%04d", best + 1);
  return buf;
}

}  // namespace olivia::store
