// JobRunner: leases, heartbeats, cancel, restart recovery.
#include "olivia/server/jobs.hpp"

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <random>

#include "olivia/server/log.hpp"
#include "olivia/store/images.hpp"

#ifdef _OPENMP
#include <omp.h>
#endif

namespace olivia::server {

double unix_now() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// Linux: setpriority on the thread's tid.
void lower_thread_priority() {
  const auto tid = static_cast<id_t>(::syscall(SYS_gettid));
  ::setpriority(PRIO_PROCESS, tid, 10);
#ifdef _OPENMP
  // One thread for background work (a per-thread setting): a niced OpenMP team would
  // spin against the plan handlers on a small machine.
  omp_set_num_threads(1);
#endif
}

void JobContext::step(double fraction, std::int64_t step, std::optional<double> loss) {
  last_fraction_ = fraction;
  last_step_ = step;
  last_loss_ = loss;
  if (stopping_) throw JobStopped{"the daemon is stopping", false};
  bool ours = false, cancel = false;
  db_.write([&](store::Writer& c) {
    ours = store::heartbeat_job(c, job_.id, owner_, unix_now(), lease_s_, std::clamp(fraction, 0.0, 1.0), step, loss);
    cancel = store::cancel_requested(c, job_.id);
  });
  if (!ours) throw JobStopped{"the job's lease was lost", false};
  if (cancel) throw JobStopped{"cancelled at step " + std::to_string(step), true};
}

JobRunner::JobRunner(store::Database& db, double lease_s, int max_attempts)
    : db_(db), lease_s_(lease_s), max_attempts_(max_attempts) {
  std::random_device rd;
  owner_ = "oliviad:" + std::to_string(::getpid()) + ":" + std::to_string(rd());
}

JobRunner::~JobRunner() { stop(); }

int JobRunner::start() {
  if (worker_.joinable()) return 0;
  // One daemon per data directory: every job still marked running belongs to a
  // process that is gone, so recover them all now rather than wait for the lease.
  const int n = db_.write([&](store::Writer& c) {
    return store::recover_jobs(c, owner_, unix_now(), max_attempts_, /*force=*/true);
  });
  if (n > 0) log_warn("recovered jobs left running by an earlier process", {{"count", n}});
  worker_ = std::thread([this] { loop(); });
  return n;
}

void JobRunner::stop() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (worker_.joinable()) worker_.join();
}

void JobRunner::wake() {
  {
    std::lock_guard lock(mu_);
    woken_ = true;
  }
  cv_.notify_all();
}

void JobRunner::loop() {
  lower_thread_priority();
  while (!stopping_) {
    std::optional<store::JobRecord> job;
    try {
      job = db_.write([&](store::Writer& c) {
        store::recover_jobs(c, owner_, unix_now(), max_attempts_, false);
        return store::claim_next_job(c, owner_, unix_now(), lease_s_);
      });
    } catch (const std::exception& e) {
      log_error("job queue unavailable", {{"detail", e.what()}});
    }
    if (job) {
      busy_ = true;
      run_one(*job);
      busy_ = false;
      continue;
    }
    std::unique_lock lock(mu_);
    cv_.wait_for(lock, std::chrono::milliseconds(500), [&] { return stopping_.load() || woken_; });
    woken_ = false;
  }
}

void JobRunner::run_one(const store::JobRecord& job) {
  log_info("job started", {{"job", job.id}, {"kind", job.kind}, {"attempt", job.attempts}});
  const auto t0 = std::chrono::steady_clock::now();
  store::JobState state = store::JobState::kSucceeded;
  std::optional<std::string> error;
  nlohmann::json metrics = nlohmann::json::object();
  auto it = handlers_.find(job.kind);
  if (it == handlers_.end()) {
    state = store::JobState::kFailed;
    error = "job kind '" + job.kind + "' is not supported by this daemon";
  } else {
    JobContext ctx(db_, job, owner_, lease_s_, stopping_);
    try {
      metrics = it->second(ctx);
    } catch (const JobStopped& s) {
      if (!s.cancelled && stopping_) {
        // Leave it running with its lease: the next start requeues it.
        log_warn("job interrupted by shutdown", {{"job", job.id}});
        return;
      }
      state = s.cancelled ? store::JobState::kCancelled : store::JobState::kFailed;
      error = s.reason;
    } catch (const std::exception& e) {
      state = store::JobState::kFailed;
      error = e.what();
    }
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (metrics.is_object()) metrics["seconds"] = secs;
  try {
    db_.write([&](store::Writer& c) { store::finish_job(c, job.id, state, metrics, error); });
  } catch (const std::exception& e) {
    log_error("cannot record the end of a job", {{"job", job.id}, {"detail", e.what()}});
  }
  log_info("job finished", {{"job", job.id}, {"kind", job.kind}, {"state", state}, {"seconds", secs},
                            {"error", error ? nlohmann::json(*error) : nlohmann::json()}});
}

}  // namespace olivia::server
