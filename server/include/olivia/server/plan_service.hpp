// The plan service: what robots compute on the served model (plan, retrieve, embed),
// behind one admission gate, and the LLU buffer that plan frames are offered to.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "olivia/model/pipeline.hpp"
#include "olivia/server/config.hpp"
#include "olivia/server/engine.hpp"
#include "olivia/server/llu_buffer.hpp"
#include "olivia/server/model_service.hpp"

namespace olivia::server {

// Bounded admission for plan requests: at most `running` plans compute at once, at
// most `queue` more wait for a slot, first come first served (a freed slot is handed
// to the oldest waiter, so no request waits behind later ones: the p99 of a loaded
// daemon is a queue length, not bad luck); past that, or after waiting `max_wait`, the
// request is refused (429 with Retry-After) instead of piling up.
class AdmissionGate {
 public:
  AdmissionGate(int running, int queue)
      : queue_max_(queue), busy_(static_cast<std::size_t>(std::max(running, 0)), false) {}
  class Ticket {
   public:
    Ticket(AdmissionGate* g, int slot) : g_(g), slot_(slot) {}
    Ticket(Ticket&& o) noexcept : g_(o.g_), slot_(o.slot_) { o.g_ = nullptr; }
    Ticket(const Ticket&) = delete;
    ~Ticket() {
      if (g_) g_->release(slot_);
    }
    explicit operator bool() const { return g_ != nullptr; }
    // Which of the gate's `running` slots this ticket holds (0-based; -1 when refused).
    // No two tickets held at once share a slot.
    int slot() const { return g_ ? slot_ : -1; }

   private:
    AdmissionGate* g_;
    int slot_;
  };
  Ticket try_enter(std::chrono::milliseconds max_wait);
  int running() const;
  int waiting() const;
  int slots() const { return static_cast<int>(busy_.size()); }

 private:
  struct Waiter {
    std::condition_variable cv;
    bool granted = false;
    int slot = -1;
  };
  void release(int slot);
  const int queue_max_;
  mutable std::mutex mu_;
  std::deque<Waiter*> queue_;  // oldest first
  std::vector<bool> busy_;     // slot i held: a plan is computing in it
};

class PlanService {
 public:
  PlanService(const ServerConfig& config, store::Database& db, const store::BlobStore& blobs, ModelService& models);
  ~PlanService();
  PlanService(const PlanService&) = delete;
  PlanService& operator=(const PlanService&) = delete;

  // One request's hold on the gate: a slot, the CPU its thread is pinned to while it
  // holds it (--plan-pin: no two computing requests share a core) and the served model
  // it computes on, read when the slot was granted (a swap meanwhile does not change it).
  class Slot {
   public:
    Slot(AdmissionGate::Ticket ticket, int slots, bool pin, std::shared_ptr<const ServingModel> model);
    ~Slot();
    Slot(Slot&&) noexcept;
    Slot(const Slot&) = delete;
    Slot& operator=(const Slot&) = delete;
    Slot& operator=(Slot&&) = delete;
    const ServingModel& model() const { return *model_; }

   private:
    AdmissionGate::Ticket ticket_;
    std::shared_ptr<const ServingModel> model_;
    struct Pin;
    std::unique_ptr<Pin> pin_;
  };
  // Waits up to 2 s for a slot; nullopt when the queue is full or the wait ran out (the
  // caller answers 429). Error(kUnavailable) while no model is loaded.
  std::optional<Slot> enter();

  // A plan request as the robot sent it.
  struct PlanQuery {
    const model::RgbImage* image = nullptr;
    const model::PointCloud* lidar = nullptr;
    std::array<float, 3> goal{0, 0, 0};
    bool goal_has_phi = false;
    double v = 0, omega = 0;  // odometry, robot frame
    bool shield = false;
    bool store = true;  // offer the frame to the LLU buffer (sampled at --llu-sample)
    BufferedFrame frame;  // the encoded frame and who sent it (E_I is filled in here)
  };
  struct PlanAnswer {
    model::PlanResult result;      // over the daemon's D_T
    bool finite = true;            // false: some number is NaN or infinite; nothing was buffered
    std::string buffered = "off";  // off, sampled_out, queued, queue_full
    std::optional<std::int64_t> image_id;  // the frame's image id, once the buffer stored it
  };
  PlanAnswer plan(const Slot& slot, PlanQuery& q);
  // The k captions of D_T nearest to the image, best first.
  std::vector<model::TextBank::Hit> retrieve(const Slot& slot, const model::RgbImage& image, int k) const;
  model::RowVec embed_image(const Slot& slot, const model::RgbImage& image) const;
  model::Mat embed_texts(const Slot& slot, const std::vector<std::string>& texts) const;
  model::Mat embed_token_rows(const Slot& slot, const std::vector<std::vector<std::int32_t>>& rows) const;

  AdmissionGate& gate() { return gate_; }
  LluBuffer& buffer() { return buffer_; }
  void stop() { buffer_.stop(); }

 private:
  const ServerConfig& config_;
  ModelService& models_;
  AdmissionGate gate_;
  LluBuffer buffer_;
};

}  // namespace olivia::server
