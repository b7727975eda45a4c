// The LLU buffer's intake queue (llu_buffer.hpp).
#include "olivia/server/llu_buffer.hpp"

#include <cmath>

#include "olivia/server/jobs.hpp"
#include "olivia/server/log.hpp"
#include "olivia/store/images.hpp"

namespace olivia::server {

store::NewImage image_row(const BufferedFrame& f, const std::string& origin) {
  store::NewImage img;
  img.sha256 = f.sha256;
  img.mime = f.mime;
  img.width = f.width;
  img.height = f.height;
  img.bytes = static_cast<std::int64_t>(f.bytes.size());
  img.robot_id = f.robot_id;
  img.origin = origin;
  img.embedding = f.embedding;
  return img;
}

LluBuffer::LluBuffer(store::Database& db, const store::BlobStore& blobs, double dedup_cosine,
                     std::size_t capacity)
    : db_(db), blobs_(blobs), dedup_(dedup_cosine), capacity_(capacity) {
  try {
    auto recent = db_.read([](store::Reader& c) { return store::recent_image_embeddings(c, 256); });
    for (auto& e : recent) recent_.push_back(std::move(e));
  } catch (const std::exception&) {
  }
  worker_ = std::thread([this] { loop(); });
}

LluBuffer::~LluBuffer() {
  stop();
}

bool LluBuffer::offer(BufferedFrame f) {
  {
    std::lock_guard lock(mu_);
    if (stopping_ || queue_.size() >= capacity_) {
      ++full_;
      return false;
    }
    queue_.push_back(std::move(f));
  }
  cv_.notify_one();
  return true;
}

void LluBuffer::stop() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (worker_.joinable()) worker_.join();
}

void LluBuffer::flush() {
  std::unique_lock lock(mu_);
  idle_cv_.wait(lock, [&] { return queue_.empty() && !busy_; });
}

std::size_t LluBuffer::depth() const {
  std::lock_guard lock(mu_);
  return queue_.size();
}

LluBuffer::Counts LluBuffer::counts() const {
  return {stored_.load(), duplicate_.load(), full_.load(), sampled_out_.load(), failed_.load()};
}

bool LluBuffer::near_duplicate(const std::vector<float>& e) const {
  for (const auto& r : recent_) {
    if (r.size() != e.size()) continue;
    double dot = 0;
    for (std::size_t i = 0; i < e.size(); ++i) dot += static_cast<double>(r[i]) * e[i];
    if (dot > dedup_) return true;
  }
  return false;
}

std::optional<std::int64_t> LluBuffer::known_id(const std::string& sha256) const {
  std::lock_guard lock(mu_);
  const auto it = known_.find(sha256);
  if (it == known_.end()) return std::nullopt;
  return it->second;
}

void LluBuffer::loop() {
  lower_thread_priority();
  for (;;) {
    BufferedFrame f;
    {
      std::unique_lock lock(mu_);
      cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) {
        idle_cv_.notify_all();
        return;
      }
      f = std::move(queue_.front());
      queue_.pop_front();
      busy_ = true;
    }
    try {
      if (near_duplicate(f.embedding)) {
        ++duplicate_;
      } else {
        blobs_.put(f.sha256, f.bytes);
        const store::NewImage img = image_row(f, "plan");
        auto [id, created] =
            db_.write([&](store::Writer& c) { return store::insert_image(c, img); });
        {
          std::lock_guard lock(mu_);
          if (known_.emplace(f.sha256, id).second) {
            known_order_.push_back(f.sha256);
            if (known_order_.size() > 4096) {
              known_.erase(known_order_.front());
              known_order_.pop_front();
            }
          }
        }
        if (created) {
          ++stored_;
          recent_.push_back(std::move(f.embedding));
          if (recent_.size() > 256) recent_.pop_front();
        } else {
          ++duplicate_;
        }
      }
    } catch (const std::exception& e) {
      ++failed_;
      log_warn("LLU buffer could not store a frame", {{"detail", e.what()}});
    }
    {
      std::lock_guard lock(mu_);
      busy_ = false;
      if (queue_.empty()) idle_cv_.notify_all();
    }
  }
}

}  // namespace olivia::server
