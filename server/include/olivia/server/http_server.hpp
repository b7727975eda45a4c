// The HTTP layer: cpp-httplib behind a pimpl, so nothing else includes httplib.h.
// It reads bodies itself (so chunked bodies obey the size limit, and form-encoded
// bodies are not capped at 8 KB), maps every httplib-generated error to the API's
// error JSON, never leaks exception text into headers, and limits how long an idle
// keep-alive connection may hold a worker.
#pragma once

#include <memory>

#include "olivia/server/app.hpp"

namespace olivia::server {

class HttpServer {
 public:
  HttpServer(App& app, const ServerConfig& config);
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  // Binds the listening socket; returns the port (useful with port 0). Throws on failure.
  int bind();
  // Serves until stop(); in-flight requests finish before it returns.
  void run();
  void stop();
  bool running() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The whole daemon: App + HttpServer + model load + SIGTERM/SIGINT handling
// (readiness goes 503, in-flight requests finish, returns 0). Returns the exit code.
int run_daemon(const ServerConfig& config);

}  // namespace olivia::server
