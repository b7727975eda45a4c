// A real oliviad HTTP server on an ephemeral port, run in a thread (the cpp-httplib
// test pattern): constructed ready to serve, stopped and joined in the destructor.
#pragma once

// The project headers come first: httplib.h pulls in <resolv.h>, whose `_res` macro
// breaks Eigen's headers when they are included after it.
#include "olivia/server/app.hpp"
#include "olivia/server/http_server.hpp"
#include "olivia/store/database.hpp"
#include "test_support.hpp"

#include <httplib.h>

#include <filesystem>
#include <map>
#include <memory>
#include <thread>

namespace olivia::test {

class ServerFixture {
 public:
  // `tokens` (role, name) are created in the store before the daemon starts, so it
  // starts in the tokens-required mode (the mode is fixed at start-up); token(name).
  explicit ServerFixture(server::ServerConfig cfg = {}, bool load_model = true,
                         const std::vector<std::pair<server::Role, std::string>>& tokens = {}) {
    cfg.port = 0;
    cfg.host = cfg.host.empty() ? "127.0.0.1" : cfg.host;
    if (cfg.data_dir == "./var") cfg.data_dir = (dir_ / "data").string();
    config_ = cfg;
    if (!tokens.empty()) {
      std::filesystem::create_directories(cfg.data_dir);
      store::Database db(std::filesystem::path(cfg.data_dir) / "olivia.db");
      for (const auto& [role, name] : tokens) tokens_[name] = server::TokenAuth::create(db, role, name);
    }
    app_ = std::make_unique<server::App>(config_);
    http_ = std::make_unique<server::HttpServer>(*app_, config_);
    port_ = http_->bind();
    thread_ = std::thread([this] { http_->run(); });
    while (!http_->running()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    if (load_model) {
      app_->start_model_load();
      app_->wait_model_load();
    }
  }
  ~ServerFixture() { stop(); }

  void stop() {
    if (thread_.joinable()) {
      http_->stop();
      thread_.join();
    }
  }
  int port() const { return port_; }
  server::App& app() { return *app_; }
  httplib::Client client() const {
    httplib::Client c("127.0.0.1", port_);
    c.set_read_timeout(10, 0);
    return c;
  }
  const TempDir& dir() const { return dir_; }
  const std::string& token(const std::string& name) const { return tokens_.at(name); }

 private:
  TempDir dir_{"olivia-server"};
  server::ServerConfig config_;
  std::unique_ptr<server::App> app_;
  std::unique_ptr<server::HttpServer> http_;
  std::thread thread_;
  int port_ = 0;
  std::map<std::string, std::string> tokens_;
};

}  // namespace olivia::test
