// LluBuffer: a bounded queue from plan handlers to the LLU buffer (paper IV-A.2). A plan
// offers its frame and never waits; one niced worker thread drops near-duplicates by E_I
// cosine, writes the blob and inserts the image row.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include "olivia/store/blobs.hpp"
#include "olivia/store/database.hpp"
#include "olivia/store/images.hpp"

namespace olivia::server {

// One encoded camera frame as the daemon keeps it: offered to the LLU buffer by a plan
// request, or uploaded by an operator.
struct BufferedFrame {
  std::string bytes, sha256, mime;
  int width = 0, height = 0;
  std::optional<std::string> robot_id;
  std::vector<float> embedding;  // E_I, normalised
};

// The images row of a frame whose blob is stored under its sha256; `origin` says where
// it came from ("plan": the buffer; "upload": an operator's).
store::NewImage image_row(const BufferedFrame& f, const std::string& origin);

class LluBuffer {
 public:
  // on_stored(image_id) runs on the buffer's thread after a new image is inserted.
  LluBuffer(store::Database& db, const store::BlobStore& blobs, double dedup_cosine,
            std::size_t capacity);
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
  std::deque<std::vector<float>> recent_;                // the last stored embeddings
  std::unordered_map<std::string, std::int64_t> known_;  // sha256 -> image id (under mu_)
  std::deque<std::string> known_order_;                  // eviction order of known_
  std::atomic<std::uint64_t> stored_{0}, duplicate_{0}, full_{0}, sampled_out_{0}, failed_{0};
  std::thread worker_;
};

}  // namespace olivia::server
