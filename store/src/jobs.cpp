// Table `jobs`.
#include "olivia/store/jobs.hpp"

#include <array>
#include <tuple>

#include "sql.hpp"

namespace olivia::store {

namespace {

constexpr NameTable<JobState, 5> kJobState{{{JobState::kQueued, "queued"},
                                            {JobState::kRunning, "running"},
                                            {JobState::kSucceeded, "succeeded"},
                                            {JobState::kFailed, "failed"},
                                            {JobState::kCancelled, "cancelled"}}};

const char* kJobCols =
    "id, kind, state, params, progress, step, loss, metrics, error, attempts, lease_owner, "
    "lease_until, "
    "heartbeat_at, cancel_requested, created_at, started_at, finished_at";

JobRecord job_from(const Statement& st) {
  JobRecord j;
  j.id = st.col_int(0);
  j.kind = st.col_text(1);
  j.state = state_column(st, 2, kJobState, "jobs.state");
  j.params = parse_json_or_empty(st.col_text(3));
  j.progress = st.col_double(4);
  j.step = st.col_int(5);
  if (!st.col_is_null(6)) j.loss = st.col_double(6);
  j.metrics = parse_json_or_empty(st.col_text(7));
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

const char* to_string(JobState s) noexcept {
  return name_in(kJobState, s);
}

std::optional<JobState> parse_job_state(std::string_view s) noexcept {
  return parse_in(kJobState, s);
}

bool valid_job_kind(const std::string& k) {
  return k == "llu_update" || k == "rebuild_bank" || k == "train" || k == "teacher_run";
}

nlohmann::json JobRecord::to_json() const {
  auto opt = [](const auto& o) { return o ? nlohmann::json(*o) : nlohmann::json(); };
  return {{"id", id},
          {"kind", kind},
          {"state", to_string(state)},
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

std::int64_t enqueue_job(Writer& w, const std::string& kind, const nlohmann::json& params) {
  if (!valid_job_kind(kind))
    throw StoreError(ErrorKind::kInvalidArgument, "kind: unknown job kind '" + kind + "'");
  Connection& c = sql(w);
  c.prepare("INSERT INTO jobs(kind, params) VALUES (?1, ?2)")
      .bind(1, kind)
      .bind(2, params.dump())
      .run();
  return c.last_insert_rowid();
}

std::optional<JobRecord> get_job(Reader& r, std::int64_t id) {
  auto st = sql(r).prepare(std::string("SELECT ") + kJobCols + " FROM jobs WHERE id = ?1");
  st.bind(1, id);
  return first_row(st, job_from);
}

std::optional<JobRecord> latest_job(Reader& r, const std::string& kind) {
  auto st = sql(r).prepare(std::string("SELECT ") + kJobCols +
                           " FROM jobs WHERE kind = ?1 ORDER BY id DESC LIMIT 1");
  st.bind(1, kind);
  return first_row(st, job_from);
}

std::vector<JobRecord> list_jobs(Reader& r, const JobFilter& f, const Page& p) {
  auto st = sql(r).prepare(
      std::string("SELECT ") + kJobCols +
      " FROM jobs WHERE (?1 IS NULL OR state = ?1) AND (?2 IS NULL OR kind = ?2) AND id > ?3"
      " ORDER BY id LIMIT ?4");
  st.bind(1, name_or_null(f.state));
  st.bind(2, f.kind);
  bind_page(st, 3, p);
  return all_rows(st, job_from);
}

std::vector<std::pair<JobState, std::int64_t>> count_jobs_by_state(Reader& r) {
  auto st = sql(r).prepare("SELECT state, COUNT(*) FROM jobs GROUP BY state ORDER BY state");
  std::vector<std::pair<JobState, std::int64_t>> out;
  while (st.step()) out.emplace_back(state_column(st, 0, kJobState, "jobs.state"), st.col_int(1));
  return out;
}

bool job_pending(Reader& r, const std::string& kind) {
  auto st = sql(r).prepare(
      "SELECT 1 FROM jobs WHERE kind = ?1 AND state IN ('queued', 'running') LIMIT 1");
  st.bind(1, kind);
  return st.step();
}

std::optional<JobRecord> claim_next_job(Writer& w, const std::string& owner, double now,
                                        double lease_s) {
  Connection& c = sql(w);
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
  return get_job(w, id);
}

bool heartbeat_job(Writer& w, std::int64_t id, const std::string& owner, double now, double lease_s,
                   double progress, std::int64_t step, std::optional<double> loss) {
  Connection& c = sql(w);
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

void finish_job(Writer& w, std::int64_t id, JobState state, const nlohmann::json& metrics,
                const std::optional<std::string>& error) {
  if (!is_final(state)) {
    throw StoreError(ErrorKind::kInvalidArgument,
                     std::string("finish_job: '") + to_string(state) + "' is not final");
  }
  sql(w)
      .prepare(
          "UPDATE jobs SET state = ?2, metrics = ?3, error = ?4, lease_owner = NULL, lease_until = "
          "NULL, "
          "progress = CASE WHEN ?2 = 'succeeded' THEN 1 ELSE progress END, "
          "finished_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now') WHERE id = ?1")
      .bind(1, id)
      .bind(2, to_string(state))
      .bind(3, metrics.dump())
      .bind(4, error)
      .run();
}

std::optional<JobState> request_cancel(Writer& w, std::int64_t id) {
  auto j = get_job(w, id);
  if (!j) return std::nullopt;
  if (j->state == JobState::kQueued) {
    finish_job(w, id, JobState::kCancelled, j->metrics, std::string("cancelled before it started"));
    return JobState::kCancelled;
  }
  if (j->state == JobState::kRunning) {
    sql(w).prepare("UPDATE jobs SET cancel_requested = 1 WHERE id = ?1").bind(1, id).run();
  }
  return j->state;
}

bool cancel_requested(Reader& r, std::int64_t id) {
  auto st = sql(r).prepare("SELECT cancel_requested FROM jobs WHERE id = ?1");
  st.bind(1, id);
  return st.step() && st.col_int(0) != 0;
}

int recover_jobs(Writer& w, const std::string& owner, double now, int max_attempts, bool force) {
  Connection& c = sql(w);
  auto st = c.prepare(
      "SELECT id, attempts, cancel_requested FROM jobs WHERE state = 'running' AND "
      "(lease_owner IS NULL OR lease_owner != ?1) AND (?2 OR lease_until IS NULL OR lease_until < "
      "?3)");
  st.bind(1, owner).bind(2, force ? 1 : 0).bind(3, now);
  std::vector<std::tuple<std::int64_t, int, bool>> found;
  while (st.step())
    found.emplace_back(st.col_int(0), static_cast<int>(st.col_int(1)), st.col_int(2) != 0);
  for (auto [id, attempts, cancel] : found) {
    if (cancel) {
      finish_job(w, id, JobState::kCancelled, nlohmann::json::object(),
                 std::string("cancelled; the daemon stopped"));
    } else if (attempts < max_attempts) {
      c.prepare(
           "UPDATE jobs SET state = 'queued', lease_owner = NULL, lease_until = NULL, "
           "error = 'requeued: its lease expired (the daemon stopped while it ran)' WHERE id = ?1")
          .bind(1, id)
          .run();
    } else {
      finish_job(w, id, JobState::kFailed, nlohmann::json::object(),
                 std::string("interrupted: its lease expired after ") + std::to_string(attempts) +
                     " attempt(s)");
    }
  }
  return static_cast<int>(found.size());
}

}  // namespace olivia::store
