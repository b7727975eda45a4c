// Model versions, jobs with leases and heartbeats, and the text bank D_T.
#include <cstdio>

#include "olivia/store/records.hpp"

namespace olivia::store {

namespace {
nlohmann::json parse_or_empty(const std::string& s) {
  auto j = nlohmann::json::parse(s, nullptr, false);
  return j.is_discarded() ? nlohmann::json::object() : j;
}
}  // namespace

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
  m.card = parse_or_empty(st.col_text(3));
  m.active = st.col_int(4) != 0;
  m.created_at = st.col_text(5);
  return m;
}
}  // namespace

void insert_model(Connection& c, const ModelRecord& m) {
  if (get_model(c, m.version)) throw StoreError(ErrorKind::kConflict, "model version " + m.version + " exists");
  std::optional<std::string> parent = m.parent;
  if (parent && !get_model(c, *parent)) parent.reset();  // a parent outside the store (the bundled default)
  c.prepare("INSERT INTO models(version, dir, parent, card, active) VALUES (?1, ?2, ?3, ?4, 0)")
      .bind(1, m.version)
      .bind(2, m.dir)
      .bind(3, parent)
      .bind(4, m.card.dump())
      .run();
  if (m.active) set_active_model(c, m.version);
}

std::optional<ModelRecord> get_model(Connection& c, const std::string& version) {
  auto st = c.prepare(std::string("SELECT ") + kModelCols + " FROM models WHERE version = ?1");
  st.bind(1, version);
  if (!st.step()) return std::nullopt;
  return model_from(st);
}

std::vector<ModelRecord> list_models(Connection& c) {
  auto st = c.prepare(std::string("SELECT ") + kModelCols + " FROM models ORDER BY version");
  std::vector<ModelRecord> out;
  while (st.step()) out.push_back(model_from(st));
  return out;
}

std::optional<ModelRecord> active_model(Connection& c) {
  auto st = c.prepare(std::string("SELECT ") + kModelCols + " FROM models WHERE active = 1");
  if (!st.step()) return std::nullopt;
  return model_from(st);
}

void set_active_model(Connection& c, const std::string& version) {
  if (!get_model(c, version)) throw StoreError(ErrorKind::kNotFound, "model version " + version + " does not exist");
  c.exec("UPDATE models SET active = 0 WHERE active = 1");
  c.prepare("UPDATE models SET active = 1 WHERE version = ?1").bind(1, version).run();
}

std::string next_model_version(Connection& c) {
  int best = 0;
  auto st = c.prepare("SELECT version FROM models");
  while (st.step()) {
    const auto v = st.col_text(0);
    int n = 0;
    if (v.size() > 1 && v[0] == 'v' && std::sscanf(v.c_str() + 1, "%d", &n) == 1) best = std::max(best, n);
  }
  char buf[16];
  std::snprintf(buf, sizeof buf, "v%04d", best + 1);
  return buf;
}

// ---- jobs -----------------------------------------------------------------------

bool valid_job_kind(const std::string& k) {
  return k == "llu_update" || k == "rebuild_bank" || k == "train" || k == "teacher_run";
}

namespace {
const char* kJobCols =
    "id, kind, state, params, progress, step, loss, metrics, error, attempts, lease_owner, lease_until, "
    "heartbeat_at, cancel_requested, created_at, started_at, finished_at";
JobRecord job_from(const Statement& st) {
  JobRecord j;
  j.id = st.col_int(0);
  j.kind = st.col_text(1);
  j.state = st.col_text(2);
  j.params = parse_or_empty(st.col_text(3));
  j.progress = st.col_double(4);
  j.step = st.col_int(5);
  if (!st.col_is_null(6)) j.loss = st.col_double(6);
  j.metrics = parse_or_empty(st.col_text(7));
  j.error = st.col_opt_text(8);
  j.attempts = static_cast<int>(st.col_int(9));
  j.lease_owner = st.col_opt_text(10);
  if (!st.col_is_null(11)) j.lease_until = st.col_double(11);
  if (!st.col_is_null(12)) j.heartbeat_at = st.col_double(12);
  j.cancel_requested = st.col_int(13) != 0;
  j.created_at = st.col_text(14);
  j.started_at = st.col_opt_text(15);
  j.finished_at = st.col_opt_text(16);
  return j;
}
}  // namespace

nlohmann::json JobRecord::to_json() const {
  auto opt = [](const auto& o) { return o ? nlohmann::json(*o) : nlohmann::json(); };
  return {{"id", id},
          {"kind", kind},
          {"state", state},
          {"params", params},
          {"progress", {{"fraction", progress}, {"step", step}, {"loss", opt(loss)}}},
          {"metrics", metrics},
          {"error", opt(error)},
          {"attempts", attempts},
          {"cancel_requested", cancel_requested},
          {"heartbeat_at", opt(heartbeat_at)},
          {"created_at", created_at},
          {"started_at", opt(started_at)},
          {"finished_at", opt(finished_at)}};
}

std::int64_t enqueue_job(Connection& c, const std::string& kind, const nlohmann::json& params) {
  if (!valid_job_kind(kind)) throw StoreError(ErrorKind::kInvalidArgument, "kind: unknown job kind '" + kind + "'");
  c.prepare("INSERT INTO jobs(kind, params) VALUES (?1, ?2)").bind(1, kind).bind(2, params.dump()).run();
  return c.last_insert_rowid();
}

std::optional<JobRecord> get_job(Connection& c, std::int64_t id) {
  auto st = c.prepare(std::string("SELECT ") + kJobCols + " FROM jobs WHERE id = ?1");
  st.bind(1, id);
  if (!st.step()) return std::nullopt;
  return job_from(st);
}

std::vector<JobRecord> list_jobs(Connection& c, const JobFilter& f, const Page& p) {
  auto st = c.prepare(std::string("SELECT ") + kJobCols +
                      " FROM jobs WHERE (?1 IS NULL OR state = ?1) AND (?2 IS NULL OR kind = ?2) AND id > ?3"
                      " ORDER BY id LIMIT ?4");
  st.bind(1, f.state).bind(2, f.kind).bind(3, p.cursor.value_or(0)).bind(4, p.limit);
  std::vector<JobRecord> out;
  while (st.step()) out.push_back(job_from(st));
  return out;
}

bool job_pending(Connection& c, const std::string& kind) {
  auto st = c.prepare("SELECT 1 FROM jobs WHERE kind = ?1 AND state IN ('queued', 'running') LIMIT 1");
  st.bind(1, kind);
  return st.step();
}

std::optional<JobRecord> claim_next_job(Connection& c, const std::string& owner, double now, double lease_s) {
  auto st = c.prepare("SELECT id FROM jobs WHERE state = 'queued' ORDER BY id LIMIT 1");
  if (!st.step()) return std::nullopt;
  const auto id = st.col_int(0);
  c.prepare(
       "UPDATE jobs SET state = 'running', lease_owner = ?2, lease_until = ?3, heartbeat_at = ?4, "
       "attempts = attempts + 1, started_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now') WHERE id = ?1")
      .bind(1, id)
      .bind(2, owner)
      .bind(3, now + lease_s)
      .bind(4, now)
      .run();
  return get_job(c, id);
}

bool heartbeat_job(Connection& c, std::int64_t id, const std::string& owner, double now, double lease_s,
                   double progress, std::int64_t step, std::optional<double> loss) {
  c.prepare(
       "UPDATE jobs SET lease_until = ?3, heartbeat_at = ?4, progress = ?5, step = ?6, loss = ?7 "
       "WHERE id = ?1 AND lease_owner = ?2 AND state = 'running'")
      .bind(1, id)
      .bind(2, owner)
      .bind(3, now + lease_s)
      .bind(4, now)
      .bind(5, progress)
      .bind(6, step)
      .bind(7, loss)
      .run();
  return c.changes() > 0;
}

void finish_job(Connection& c, std::int64_t id, const std::string& state, const nlohmann::json& metrics,
                const std::optional<std::string>& error) {
  c.prepare(
       "UPDATE jobs SET state = ?2, metrics = ?3, error = ?4, lease_owner = NULL, lease_until = NULL, "
       "progress = CASE WHEN ?2 = 'succeeded' THEN 1 ELSE progress END, "
       "finished_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now') WHERE id = ?1")
      .bind(1, id)
      .bind(2, state)
      .bind(3, metrics.dump())
      .bind(4, error)
      .run();
}

std::optional<std::string> request_cancel(Connection& c, std::int64_t id) {
  auto j = get_job(c, id);
  if (!j) return std::nullopt;
  if (j->state == "queued") {
    finish_job(c, id, "cancelled", j->metrics, std::string("cancelled before it started"));
    return std::string("cancelled");
  }
  if (j->state == "running") {
    c.prepare("UPDATE jobs SET cancel_requested = 1 WHERE id = ?1").bind(1, id).run();
  }
  return j->state;
}

bool cancel_requested(Connection& c, std::int64_t id) {
  auto st = c.prepare("SELECT cancel_requested FROM jobs WHERE id = ?1");
  st.bind(1, id);
  return st.step() && st.col_int(0) != 0;
}

int recover_jobs(Connection& c, const std::string& owner, double now, int max_attempts, bool force) {
  auto st = c.prepare(
      "SELECT id, attempts, cancel_requested FROM jobs WHERE state = 'running' AND "
      "(lease_owner IS NULL OR lease_owner != ?1) AND (?2 OR lease_until IS NULL OR lease_until < ?3)");
  st.bind(1, owner).bind(2, force ? 1 : 0).bind(3, now);
  std::vector<std::tuple<std::int64_t, int, bool>> found;
  while (st.step()) found.emplace_back(st.col_int(0), static_cast<int>(st.col_int(1)), st.col_int(2) != 0);
  for (auto [id, attempts, cancel] : found) {
    if (cancel) {
      finish_job(c, id, "cancelled", nlohmann::json::object(), std::string("cancelled; the daemon stopped"));
    } else if (attempts < max_attempts) {
      c.prepare(
           "UPDATE jobs SET state = 'queued', lease_owner = NULL, lease_until = NULL, "
           "error = 'requeued: its lease expired (the daemon stopped while it ran)' WHERE id = ?1")
          .bind(1, id)
          .run();
    } else {
      finish_job(c, id, "failed", nlohmann::json::object(),
                 std::string("interrupted: its lease expired after ") + std::to_string(attempts) + " attempt(s)");
    }
  }
  return static_cast<int>(found.size());
}

// ---- text bank --------------------------------------------------------------------

void replace_bank(Connection& c, const std::string& model_version, const std::vector<BankEntry>& entries) {
  c.prepare("DELETE FROM bank_entries WHERE model_version = ?1").bind(1, model_version).run();
  for (const auto& e : entries) append_bank_entry(c, model_version, e);
}

std::int64_t append_bank_entry(Connection& c, const std::string& model_version, const BankEntry& e) {
  auto blob = floats_to_blob(e.embedding);
  auto st = c.prepare("INSERT INTO bank_entries(model_version, caption_id, text, embedding) VALUES (?1, ?2, ?3, ?4)");
  st.bind(1, model_version).bind(2, e.caption_id).bind(3, e.text).bind_blob(4, blob.data(), blob.size());
  st.run();
  return c.last_insert_rowid();
}

std::vector<BankEntry> load_bank(Connection& c, const std::string& model_version) {
  auto st = c.prepare(
      "SELECT id, caption_id, text, embedding FROM bank_entries WHERE model_version = ?1 ORDER BY id");
  st.bind(1, model_version);
  std::vector<BankEntry> out;
  while (st.step()) out.push_back({st.col_int(0), st.col_opt_int(1), st.col_text(2), blob_to_floats(st.col_blob(3))});
  return out;
}

std::int64_t bank_size(Connection& c, const std::string& model_version) {
  auto st = c.prepare("SELECT COUNT(*) FROM bank_entries WHERE model_version = ?1");
  st.bind(1, model_version);
  st.step();
  return st.col_int(0);
}

void remove_bank_caption(Connection& c, std::int64_t caption_id) {
  c.prepare("DELETE FROM bank_entries WHERE caption_id = ?1").bind(1, caption_id).run();
}

}  // namespace olivia::store
