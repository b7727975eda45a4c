// Connection handling for the HTTP layer (part of the seam: only http_*.cpp include
// httplib.h). cpp-httplib 0.11 gives each accepted socket a worker for the life of the
// connection, idle keep-alive time and slow header bytes included, and its read timeout
// restarts at every byte. ConnectionServer keeps httplib's parser and router
// (Server::process_request, which the library leaves protected for subclasses) and
// replaces what surrounds it:
//   - admission at accept: at most `max_connections` open, `max_per_client` from one
//     address; past either, a raw 503 with Retry-After and the error JSON, then close;
//   - one reactor thread (epoll) that holds every idle or half-received connection and
//     reads its header bytes (and a body up to `prebuffer_body_bytes`) without a worker;
//   - a pool of `workers` threads that run process_request on complete requests, first
//     come first served, and hand the connection back to the reactor after the answer;
//   - a total deadline for reading a request, headers and body, from its first byte
//     (408 and close past it), and an idle keep-alive timeout.
// DECISIONS.md ("HTTP") says why and what was measured.
#pragma once

// Include it after the project's headers: httplib.h's <resolv.h> defines `_res`, which
// breaks Eigen's headers when they come after it.
#include <chrono>
#include <cstddef>
#include <functional>
#include <memory>

#include <httplib.h>

namespace olivia::server {

struct ConnectionLimits {
  int workers = 80;             // threads running requests (idle connections hold none)
  int max_connections = 1000;   // open connections in total
  int max_per_client = 256;     // open connections from one client address
  std::chrono::milliseconds keep_alive{5000};     // an idle connection is closed after this
  std::chrono::milliseconds request_read{10000};  // headers + body of one request, from its first byte
  std::chrono::milliseconds write_stall{10000};   // longest one write may wait for the client
  std::size_t prebuffer_header_bytes = 64 << 10;  // read by the reactor before a worker takes over
  std::size_t prebuffer_body_bytes = 1 << 20;     // a Content-Length body up to this is read by the reactor too
};

// True when the request this worker thread is serving ran out of --read-timeout while
// its body was being read (the HTTP layer answers 408 instead of 400).
bool request_read_timed_out();

class ConnectionServer : public httplib::Server {
 public:
  explicit ConnectionServer(ConnectionLimits limits);
  ~ConnectionServer() override;
  ConnectionServer(const ConnectionServer&) = delete;
  ConnectionServer& operator=(const ConnectionServer&) = delete;

  // After bind: httplib 0.11 listens with a backlog of 5; a burst of robots connecting
  // at once would wait a second for a SYN retry. Raises it to SOMAXCONN.
  void raise_backlog();
  // Connections open now (tests, logs).
  int open_connections() const;
  // Called on every request once its headers are parsed, before routing (httplib's
  // setup_request): the HTTP layer rewrites what httplib must not handle itself.
  std::function<void(httplib::Request&)> request_setup;

  struct Impl;

 private:
  // httplib's accept loop calls this (through its task queue, which here runs it on the
  // accept thread at once): admission, then the socket belongs to the reactor.
  bool process_and_close_socket(socket_t sock) override;
  std::unique_ptr<Impl> impl_;
};

}  // namespace olivia::server
