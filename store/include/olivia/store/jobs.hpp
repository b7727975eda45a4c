// Table `jobs`: background jobs with leases, heartbeats, progress and cancellation.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "olivia/store/database.hpp"

namespace olivia::store {

enum class JobState { kQueued, kRunning, kSucceeded, kFailed, kCancelled };
const char* to_string(JobState s) noexcept;
std::optional<JobState> parse_job_state(std::string_view s) noexcept;
// As JSON: the same strings (so a state never turns into a number in an answer or a log).
NLOHMANN_JSON_SERIALIZE_ENUM(JobState, {{JobState::kQueued, "queued"},
                                        {JobState::kRunning, "running"},
                                        {JobState::kSucceeded, "succeeded"},
                                        {JobState::kFailed, "failed"},
                                        {JobState::kCancelled, "cancelled"}})
inline bool is_final(JobState s) noexcept {
  return s == JobState::kSucceeded || s == JobState::kFailed || s == JobState::kCancelled;
}

struct JobRecord {
  std::int64_t id = 0;
  std::string kind;
  JobState state = JobState::kQueued;
  nlohmann::json params, metrics;
  double progress = 0;
  std::int64_t step = 0;
  std::optional<double> loss;
  std::optional<std::string> error;
  int attempts = 0;
  std::optional<std::string> lease_owner;
  std::optional<double> lease_until, heartbeat_at;
  bool cancel_requested = false;
  std::string created_at;
  std::optional<std::string> started_at, finished_at;
  bool finished() const { return is_final(state); }
  nlohmann::json to_json() const;
};

bool valid_job_kind(const std::string& kind);
std::int64_t enqueue_job(Writer& w, const std::string& kind, const nlohmann::json& params);
std::optional<JobRecord> get_job(Reader& r, std::int64_t id);
// The newest job of this kind, if any.
std::optional<JobRecord> latest_job(Reader& r, const std::string& kind);
struct JobFilter {
  std::optional<JobState> state;
  std::optional<std::string> kind;
};
std::vector<JobRecord> list_jobs(Reader& r, const JobFilter& f, const Page& p);
// How many jobs are in each state (states with none left out).
std::vector<std::pair<JobState, std::int64_t>> count_jobs_by_state(Reader& r);
// True when a job of this kind is queued or running.
bool job_pending(Reader& r, const std::string& kind);
// Takes the oldest queued job: state running, lease to `owner` until now + lease_s.
std::optional<JobRecord> claim_next_job(Writer& w, const std::string& owner, double now,
                                        double lease_s);
// Extends the lease and records progress. Returns false when the lease is no longer
// ours (the job was recovered elsewhere) — the worker must stop.
bool heartbeat_job(Writer& w, std::int64_t id, const std::string& owner, double now, double lease_s,
                   double progress, std::int64_t step, std::optional<double> loss);
// `state` must be final (kInvalidArgument otherwise).
void finish_job(Writer& w, std::int64_t id, JobState state, const nlohmann::json& metrics,
                const std::optional<std::string>& error);
// queued -> cancelled at once; running -> cancel_requested (the worker stops at its
// next step). Returns the job's state after the call; nullopt when unknown.
std::optional<JobState> request_cancel(Writer& w, std::int64_t id);
bool cancel_requested(Reader& r, std::int64_t id);
// Jobs left running by an owner other than `owner` whose lease has expired (or every
// running job not ours when force): requeued while attempts < max_attempts, else
// failed. Returns how many were recovered.
int recover_jobs(Writer& w, const std::string& owner, double now, int max_attempts, bool force);

}  // namespace olivia::store
