// Background work of the daemon, none of it on a plan handler's thread:
//  - JobRunner: one worker thread (nice +10) that claims queued jobs from the store
//    under a lease, heartbeats while it runs them, and honours cancel requests at
//    each step. At start it recovers jobs a previous process left running.
// The LLU buffer's intake queue is llu_buffer.hpp's.
#pragma once

#include <atomic>
#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include "olivia/store/blobs.hpp"
#include "olivia/store/jobs.hpp"

namespace olivia::server {

// Thrown by JobContext::step when the job should stop (cancel requested, lease lost,
// daemon stopping).
struct JobStopped {
  std::string reason;
  bool cancelled;
};

class JobContext {
 public:
  JobContext(store::Database& db, const store::JobRecord& job, std::string owner, double lease_s,
             const std::atomic<bool>& stopping)
      : db_(db), job_(job), owner_(std::move(owner)), lease_s_(lease_s), stopping_(stopping) {}
  const store::JobRecord& job() const { return job_; }
  // Records progress (0..1), heartbeats the lease and throws JobStopped when the job
  // must stop. Call it at every step.
  void step(double fraction, std::int64_t step, std::optional<double> loss = std::nullopt);
  void check() { step(last_fraction_, last_step_, last_loss_); }

 private:
  store::Database& db_;
  store::JobRecord job_;
  std::string owner_;
  double lease_s_;
  const std::atomic<bool>& stopping_;
  double last_fraction_ = 0;
  std::int64_t last_step_ = 0;
  std::optional<double> last_loss_;
};

double unix_now();
// Lowers the calling thread's scheduling priority (nice +10) and, with OpenMP, its team
// to one thread: every background worker (jobs, the LLU buffer) calls it first.
void lower_thread_priority();

class JobRunner {
 public:
  // Returns the job's metrics; throws to fail it (message stored as its error).
  using Handler = std::function<nlohmann::json(JobContext&)>;
  JobRunner(store::Database& db, double lease_s, int max_attempts);
  ~JobRunner();
  void add_handler(const std::string& kind, Handler h) { handlers_[kind] = std::move(h); }
  // Recovers jobs left running by an earlier process, then starts the worker.
  int start();
  void stop();
  void wake();  // a job was queued
  const std::string& owner() const { return owner_; }
  bool busy() const { return busy_; }

 private:
  void loop();
  void run_one(const store::JobRecord& job);
  store::Database& db_;
  double lease_s_;
  int max_attempts_;
  std::string owner_;
  std::map<std::string, Handler> handlers_;
  std::atomic<bool> stopping_{false};
  std::atomic<bool> busy_{false};
  std::mutex mu_;
  std::condition_variable cv_;
  bool woken_ = false;
  std::thread worker_;
};

}  // namespace olivia::server
