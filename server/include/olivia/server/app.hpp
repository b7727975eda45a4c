// The daemon's application object: the store, auth, metrics, the model slot and
// the routes. handle() is the whole request path below the HTTP layer: request id,
// routing (404/405), authentication and roles, the handler, error mapping, metrics
// and the access log line (--access-log). It never throws.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "olivia/server/auth.hpp"
#include "olivia/server/config.hpp"
#include "olivia/server/engine.hpp"
#include "olivia/server/jobs.hpp"
#include "olivia/server/llu_buffer.hpp"
#include "olivia/server/teacher.hpp"
#include "olivia/server/http_types.hpp"
#include "olivia/server/metrics.hpp"
#include "olivia/store/database.hpp"
#include "olivia/store/records.hpp"
#include "olivia/store/storage.hpp"

namespace olivia::server {

class ModelSlot {
 public:
  std::shared_ptr<const ServingModel> get() const {
    std::lock_guard lock(mu_);
    return model_;
  }
  void set(std::shared_ptr<const ServingModel> m) {
    std::lock_guard lock(mu_);
    model_ = std::move(m);
  }

 private:
  mutable std::mutex mu_;
  std::shared_ptr<const ServingModel> model_;
};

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

class App {
 public:
  // Opens the store under config.data_dir (throws StoreError on a bad database) and
  // registers the routes. Does not load the model: call start_model_load().
  explicit App(ServerConfig config);
  ~App();
  App(const App&) = delete;
  App& operator=(const App&) = delete;

  Response handle(Request& req);
  // Adds a route (the feature modules register theirs through this).
  void add_route(Route r) { router_.add(std::move(r)); }

  // Loads the model on a background thread (the HTTP server is already up).
  void start_model_load();
  void wait_model_load();  // joins the loader (tests, shutdown)
  void begin_drain() { draining_ = true; }
  bool draining() const { return draining_; }

  // Why /readyz is 503, or "" when ready.
  std::string not_ready_reason() const;
  // Whether the blob store takes writes now: a one-byte write into it, probed at most
  // every 5 s (every second while it fails, and at once after a write answered 507).
  // full() (ENOSPC, EDQUOT): /readyz stays 200 with "store": "full", plans go on, writes
  // answer 507 until space is back; any other failure (a read-only mount, permissions):
  // /readyz answers 503. Plans never wait for it; nothing is sticky.
  store::WriteProbe storage_state();

  const ServerConfig& config() const { return config_; }
  const Router& router() const { return router_; }
  Metrics& metrics() { return metrics_; }
  store::Database& db() { return *db_; }
  TokenAuth& auth() { return *auth_; }
  ModelSlot& model() { return model_; }
  const store::BlobStore& blobs() const { return *blobs_; }
  AdmissionGate& plan_gate() { return *plan_gate_; }
  LluBuffer& buffer() { return *buffer_; }
  JobRunner& jobs() { return *jobs_; }
  const Teacher* teacher() const { return teacher_.get(); }
  TeacherJob* teacher_job() { return teacher_job_.get(); }
  // The served model, or 503 while none is loaded.
  std::shared_ptr<const ServingModel> serving() const;

  // ---- the lifelong-learning loop (app_lifecycle.cpp) ----
  // D_T for `m`: the stored bank of its version, else seed captions (a randomised
  // subset of --bank-seed or the version's bank.jsonl, size --bank-size) plus every
  // accepted caption, embedded with m's F_T and stored.
  std::shared_ptr<const model::TextBank> bank_for(const ServingModel& m, bool rebuild);
  // Loads a stored version, attaches its bank, marks it active in the store (audit
  // log) and swaps it in. Plans in flight finish on the model they hold.
  std::shared_ptr<const ServingModel> activate_version(const std::string& version, const std::string& actor);
  // After a caption changed: keeps D_T in step and queues llu_update when |B| images
  // have accepted captions.
  void caption_changed(std::int64_t caption_id) { captions_changed({caption_id}); }
  // The same for many captions at once (an import): one new D_T, not one per caption.
  void captions_changed(const std::vector<std::int64_t>& caption_ids);
  // Queues an llu_update job when --llu-batch captioned images wait and none is pending.
  std::optional<std::int64_t> maybe_queue_llu(const std::string& actor);
  std::filesystem::path models_dir() const;
  void stop_background();  // stops the job and buffer threads (before the store closes)

 private:
  void register_service_routes();
  void register_feature_routes();
  void register_job_handlers();
  // Job bodies, one file each (job_rebuild_bank.cpp, job_llu_update.cpp, job_train.cpp;
  // teacher_run is TeacherJob's, teacher.cpp).
  nlohmann::json run_rebuild_bank(JobContext& ctx);
  nlohmann::json run_llu_update(JobContext& ctx);
  nlohmann::json run_train(JobContext& ctx);
  // What the fine-tuning jobs share (finetune_commit.cpp): the version a job starts from
  // and the audit mark commit_finetuned() compares with, read together under the swap
  // lock (no activation can fall between them); then the commit of a gated result.
  struct FinetuneStart {
    std::shared_ptr<const ServingModel> parent;
    std::int64_t audit_mark = 0;
  };
  FinetuneStart begin_finetune();
  std::string commit_finetuned(JobContext& ctx, const FinetuneStart& from, model::ClipModel& clip,
                               nlohmann::json& metrics, const std::vector<std::int64_t>& image_ids,
                               const std::string& kind);
  std::filesystem::path resolve_model_dir(std::string& version, bool& from_store) const;
  // After the store's active version failed to load at start-up: its ancestors, then
  // the other versions newest first; the first that loads becomes active (audited).
  std::shared_ptr<const ServingModel> load_fallback(const std::string& failed, const std::string& reason);
  void publish(std::shared_ptr<const ServingModel> m);

  ServerConfig config_;
  std::unique_ptr<store::DataDirLock> data_lock_;  // first in, last out: one daemon per --data
  std::unique_ptr<store::Database> db_;
  std::unique_ptr<TokenAuth> auth_;
  std::unique_ptr<store::BlobStore> blobs_;
  std::unique_ptr<AdmissionGate> plan_gate_;
  std::unique_ptr<LluBuffer> buffer_;
  std::unique_ptr<JobRunner> jobs_;
  std::unique_ptr<Teacher> teacher_;
  std::unique_ptr<TeacherJob> teacher_job_;  // the teacher_run job handler
  std::mutex bank_mu_;  // serialises changes to D_T and model swaps
  Metrics metrics_;
  Router router_;
  ModelSlot model_;
  std::atomic<bool> draining_{false};
  const std::string request_id_prefix_;  // random, drawn at start-up
  std::atomic<std::uint64_t> request_counter_{0};
  mutable std::mutex state_mu_;
  std::string model_error_ = "model not loaded yet";
  store::WriteProbe storage_probe_;
  std::chrono::steady_clock::time_point storage_checked_at_{};
  std::thread loader_;
};

// The OpenAPI 3 document served at /v1/openapi.json (server/api/openapi.json).
const std::string& openapi_spec();

}  // namespace olivia::server
