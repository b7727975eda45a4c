// Background work of the daemon, none of it on a plan handler's thread:
//  - JobRunner: one worker thread (nice +10) that claims queued jobs from the store
//    under a lease, heartbeats while it runs them, and honours cancel requests at
//    each step. At start it recovers jobs a previous process left running.
//  - LluBuffer: a bounded queue from plan handlers to the LLU buffer (paper IV-A.2):
//    near-duplicates dropped by E_I cosine, blobs written, rows inserted.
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

#include "olivia/store/records.hpp"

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

// One frame offered to the LLU buffer by a plan request.
struct BufferedFrame {
  std::string bytes, sha256, mime;
  int width = 0, height = 0;
  std::optional<std::string> robot_id;
  std::vector<float> embedding;  // E_I, normalised
};

class LluBuffer {
 public:
  // on_stored(image_id) runs on the buffer's thread after a new image is inserted.
  LluBuffer(store::Database& db, const store::BlobStore& blobs, double dedup_cosine, std::size_t capacity);
  ~LluBuffer();
  // Never blocks: false when the queue is full (the frame is dropped and counted).
  bool offer(BufferedFrame f);
  void stop();
  void flush();  // waits until the queue is empty (tests)
  struct Counts {
    std::uint64_t stored = 0, duplicate = 0, queue_full = 0, sampled_out = 0, failed = 0;
  };
  Counts counts() const;
  void count_sampled_out() { ++sampled_out_; }
  std::size_t depth() const;
  // The store id of a frame this buffer stored (the last few thousand), if any: a plan
  // answers it as image_id without touching the database.
  std::optional<std::int64_t> known_id(const std::string& sha256) const;

 private:
  void loop();
  bool near_duplicate(const std::vector<float>& e) const;
  store::Database& db_;
  const store::BlobStore& blobs_;
  double dedup_;
  std::size_t capacity_;
  mutable std::mutex mu_;
  std::condition_variable cv_, idle_cv_;
  std::deque<BufferedFrame> queue_;
  bool busy_ = false;
  bool stopping_ = false;
  std::deque<std::vector<float>> recent_;  // the last stored embeddings
  std::unordered_map<std::string, std::int64_t> known_;  // sha256 -> image id (under mu_)
  std::deque<std::string> known_order_;                  // eviction order of known_
  std::atomic<std::uint64_t> stored_{0}, duplicate_{0}, full_{0}, sampled_out_{0}, failed_{0};
  std::thread worker_;
};

}  // namespace olivia::server
