// The daemon's application object: the store, auth, metrics, the model slot and
// the routes. handle() is the whole request path below the HTTP layer: request id,
// routing (404/405), authentication and roles, the handler, error mapping, metrics
// and one JSON log line. It never throws.
#pragma once

#include <atomic>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "olivia/server/auth.hpp"
#include "olivia/server/config.hpp"
#include "olivia/server/http_types.hpp"
#include "olivia/server/metrics.hpp"
#include "olivia/store/database.hpp"

namespace olivia::server {

// A model version ready to serve. Immutable once published; plan handlers hold a
// shared_ptr for the length of a request, so a swap never pulls it from under them.
struct ServingModel {
  std::string version;
  std::filesystem::path dir;
  nlohmann::json config;
  nlohmann::json card;
};

// Loads a model version directory; throws olivia::Error naming what is missing.
std::shared_ptr<const ServingModel> load_serving_model(const std::filesystem::path& dir,
                                                       const std::string& version);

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

  const ServerConfig& config() const { return config_; }
  const Router& router() const { return router_; }
  Metrics& metrics() { return metrics_; }
  store::Database& db() { return *db_; }
  TokenAuth& auth() { return *auth_; }
  ModelSlot& model() { return model_; }

 private:
  void register_service_routes();
  std::filesystem::path resolve_model_dir(std::string& version) const;

  ServerConfig config_;
  std::unique_ptr<store::Database> db_;
  std::unique_ptr<TokenAuth> auth_;
  Metrics metrics_;
  Router router_;
  ModelSlot model_;
  std::atomic<bool> draining_{false};
  std::atomic<std::uint64_t> request_counter_{0};
  mutable std::mutex state_mu_;
  std::string model_error_ = "model not loaded yet";
  std::thread loader_;
};

// The OpenAPI 3 document served at /v1/openapi.json (server/openapi.json).
const std::string& openapi_spec();

}  // namespace olivia::server
