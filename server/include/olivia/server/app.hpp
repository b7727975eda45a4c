// The daemon's application object. handle() is the whole request path below the HTTP
// layer: request id, routing (404/405), authentication and roles, the handler, error
// mapping, metrics and the access log line (--access-log). It never throws.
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
#include "olivia/server/curation_service.hpp"
#include "olivia/server/http_types.hpp"
#include "olivia/server/job_service.hpp"
#include "olivia/server/metrics.hpp"
#include "olivia/server/model_service.hpp"
#include "olivia/server/plan_service.hpp"
#include "olivia/server/teacher.hpp"
#include "olivia/store/database.hpp"
#include "olivia/store/records.hpp"
#include "olivia/store/storage.hpp"

namespace olivia::server {

// The daemon's wiring: the store, auth and the blob store at the bottom; the services
// above them (ModelService: the served version and D_T; JobService: background jobs;
// CurationService: images and captions; PlanService: what robots compute, behind the
// admission gate); the routes over the services (each routes_*.cpp parses a request,
// calls the one service it needs and formats the answer); metrics and the request path.
class App {
 public:
  // Opens the store under config.data_dir (throws StoreError on a bad database), builds
  // the services and registers the routes. Does not load the model: call start_model_load().
  explicit App(ServerConfig config);
  ~App();
  App(const App&) = delete;
  App& operator=(const App&) = delete;

  Response handle(Request& req);
  // Adds a route beside the services' own (tests; a later role's routes).
  void add_route(Route r) { router_.add(std::move(r)); }

  // Loads the model on a background thread (the HTTP server is already up); the job
  // runner starts once that is done.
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
  ModelService& models() { return *models_; }
  JobService& jobs() { return *jobs_; }
  CurationService& curation() { return *curation_; }
  PlanService& plans() { return *plans_; }
  void stop_background();  // stops the job and buffer threads (before the store closes)

 private:
  void register_service_routes();
  void add_metrics();

  ServerConfig config_;
  std::unique_ptr<store::DataDirLock> data_lock_;  // first in, last out: one daemon per --data
  std::unique_ptr<store::Database> db_;
  std::unique_ptr<TokenAuth> auth_;
  std::unique_ptr<store::BlobStore> blobs_;
  std::unique_ptr<Teacher> teacher_;
  std::unique_ptr<TeacherJob> teacher_job_;  // the teacher_run job handler
  std::unique_ptr<ModelService> models_;
  std::unique_ptr<JobService> jobs_;
  std::unique_ptr<CurationService> curation_;
  std::unique_ptr<PlanService> plans_;
  Metrics metrics_;
  Router router_;
  std::atomic<bool> draining_{false};
  const std::string request_id_prefix_;  // random, drawn at start-up
  std::atomic<std::uint64_t> request_counter_{0};
  mutable std::mutex state_mu_;
  store::WriteProbe storage_probe_;
  std::chrono::steady_clock::time_point storage_checked_at_{};
};

// The OpenAPI 3 document served at /v1/openapi.json (server/api/openapi.json).
const std::string& openapi_spec();

}  // namespace olivia::server
