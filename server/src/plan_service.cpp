// PlanService: the admission gate, CPU pinning, plan / retrieve / embed on the served
// model, and the LLU buffer's sampling of plan frames.
#include "olivia/server/plan_service.hpp"

#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <random>
#include <thread>

#include "olivia/model/pipeline.hpp"

namespace olivia::server {

namespace {

// Holds the calling thread on one CPU while a plan computes: the slot-th CPU of those
// the thread may use, so two plans computing at once never share a
// core, and restores the thread's CPUs afterwards. Unpinned, the cores sat idle part of
// the time while plans waited: the daemon used 1.74 of 2 CPUs at 8 clients, 1.93 pinned
// (BENCHMARKS.md). Nothing changes for slot < 0, when the gate has more slots than the
// thread has CPUs (two plans would share a core while another sat free), or when a call
// fails.
class CpuPin {
 public:
  CpuPin(int slot, int slots) {
    if (slot < 0 || pthread_getaffinity_np(pthread_self(), sizeof saved_, &saved_) != 0) return;
    const int n = CPU_COUNT(&saved_);
    if (n < 2 || slots > n) return;
    int want = slot;
    for (int cpu = 0; cpu < CPU_SETSIZE; ++cpu) {
      if (!CPU_ISSET(cpu, &saved_) || want-- > 0) continue;
      cpu_set_t one;
      CPU_ZERO(&one);
      CPU_SET(cpu, &one);
      pinned_ = pthread_setaffinity_np(pthread_self(), sizeof one, &one) == 0;
      break;
    }
  }
  ~CpuPin() {
    if (pinned_) pthread_setaffinity_np(pthread_self(), sizeof saved_, &saved_);
  }
  CpuPin(const CpuPin&) = delete;
  CpuPin& operator=(const CpuPin&) = delete;

 private:
  cpu_set_t saved_{};
  bool pinned_ = false;
};

constexpr std::chrono::milliseconds kGateWait{2000};

int plan_slots(const ServerConfig& c) {
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const int workers = c.plan_workers > 0 ? c.plan_workers : cores;
  return std::min(workers, c.threads);
}

}  // namespace

AdmissionGate::Ticket AdmissionGate::try_enter(std::chrono::milliseconds max_wait) {
  std::unique_lock lock(mu_);
  if (const auto free = std::find(busy_.begin(), busy_.end(), false); free != busy_.end() && queue_.empty()) {
    *free = true;
    return Ticket(this, static_cast<int>(free - busy_.begin()));
  }
  if (static_cast<int>(queue_.size()) >= queue_max_) return Ticket(nullptr, -1);
  Waiter me;
  queue_.push_back(&me);
  // release() hands its slot over (it stays busy) and sets `granted`.
  if (me.cv.wait_for(lock, max_wait, [&] { return me.granted; })) return Ticket(this, me.slot);
  queue_.erase(std::find(queue_.begin(), queue_.end(), &me));
  return Ticket(nullptr, -1);
}

void AdmissionGate::release(int slot) {
  std::lock_guard lock(mu_);
  if (queue_.empty()) {
    busy_[static_cast<std::size_t>(slot)] = false;
    return;
  }
  Waiter* next = queue_.front();
  queue_.pop_front();
  next->granted = true;
  next->slot = slot;
  next->cv.notify_one();  // under the lock: `next` lives on its thread's stack until it wakes
}

int AdmissionGate::running() const {
  std::lock_guard lock(mu_);
  return static_cast<int>(std::count(busy_.begin(), busy_.end(), true));
}

int AdmissionGate::waiting() const {
  std::lock_guard lock(mu_);
  return static_cast<int>(queue_.size());
}

struct PlanService::Slot::Pin {
  CpuPin pin;
  Pin(int slot, int slots) : pin(slot, slots) {}
};

PlanService::Slot::Slot(AdmissionGate::Ticket ticket, int slots, bool pin, std::shared_ptr<const ServingModel> model)
    : ticket_(std::move(ticket)), model_(std::move(model)),
      pin_(std::make_unique<Pin>(pin ? ticket_.slot() : -1, slots)) {}
PlanService::Slot::~Slot() = default;
PlanService::Slot::Slot(Slot&&) noexcept = default;

PlanService::PlanService(const ServerConfig& config, store::Database& db, const store::BlobStore& blobs,
                         ModelService& models)
    : config_(config),
      models_(models),
      gate_(plan_slots(config), config.plan_queue_depth),
      buffer_(db, blobs, config.llu_dedup_cosine, static_cast<std::size_t>(config.buffer_queue)) {}

PlanService::~PlanService() { buffer_.stop(); }

std::optional<PlanService::Slot> PlanService::enter() {
  auto ticket = gate_.try_enter(kGateWait);
  if (!ticket) return std::nullopt;
  auto model = models_.serving();  // after the wait: the model served when the slot is granted
  return std::optional<Slot>(std::in_place, std::move(ticket), gate_.slots(), config_.plan_pin, std::move(model));
}

PlanService::PlanAnswer PlanService::plan(const Slot& slot, PlanQuery& q) {
  const ServingModel& m = slot.model();
  model::PlanRequest in;
  in.image = q.image;
  in.lidar = q.lidar;
  in.goal = q.goal;
  in.goal_has_phi = q.goal_has_phi;
  in.v_now = q.v;
  in.omega_now = q.omega;
  in.shield = q.shield;
  in.bank = m.bank.get();  // the daemon's D_T, not the version's seed bank
  PlanAnswer a;
  a.result = m.pipeline->plan(in);
  // Versions are smoke-planned before they serve; an input can still drive one out of
  // range. Such an answer is not sent (the caller answers 500) and its frame not kept.
  a.finite = plan_finite(a.result);
  if (!a.finite) return a;
  // The LLU buffer: sampled here, stored on the buffer's own thread.
  const std::string sha256 = q.frame.sha256;
  if (q.store) {
    thread_local std::mt19937_64 rng{std::random_device{}()};
    if (std::uniform_real_distribution<double>(0, 1)(rng) >= config_.llu_sample) {
      buffer_.count_sampled_out();
      a.buffered = "sampled_out";
    } else {
      const auto& e = a.result.image_embedding;
      q.frame.embedding.assign(e.data(), e.data() + e.size());
      a.buffered = buffer_.offer(std::move(q.frame)) ? "queued" : "queue_full";
    }
  }
  // Known only once the buffer's thread has stored the frame (a plan never waits for it).
  a.image_id = buffer_.known_id(sha256);
  return a;
}

std::vector<model::TextBank::Hit> PlanService::retrieve(const Slot& slot, const model::RgbImage& image, int k) const {
  const ServingModel& m = slot.model();
  return m.bank->top_k(m.pipeline->embed_image(image), k);
}

model::RowVec PlanService::embed_image(const Slot& slot, const model::RgbImage& image) const {
  return slot.model().pipeline->embed_image(image);
}

model::Mat PlanService::embed_texts(const Slot& slot, const std::vector<std::string>& texts) const {
  return slot.model().pipeline->embed_texts(texts);
}

model::Mat PlanService::embed_token_rows(const Slot& slot, const std::vector<std::vector<std::int32_t>>& rows) const {
  return slot.model().pipeline->embed_token_rows(rows);
}

}  // namespace olivia::server
