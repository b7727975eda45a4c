#include "olivia/server/http_server.hpp"

#include <signal.h>
#include <sys/resource.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <thread>

#include "olivia/server/log.hpp"
#include "olivia/server/multipart.hpp"
#include "olivia/server/teacher.hpp"
// Last: it includes httplib.h, whose <resolv.h> defines `_res`, which breaks Eigen.
#include "http_connections.hpp"

namespace olivia::server {

struct HttpServer::Impl {
  App& app;
  const ServerConfig& config;
  ConnectionServer svr;
  Impl(App& a, const ServerConfig& c) : app(a), config(c), svr(limits_of(c)) {}

  static ConnectionLimits limits_of(const ServerConfig& c) {
    ConnectionLimits l;
    l.workers = c.threads;
    l.max_connections = c.max_connections;
    l.max_per_client = c.max_connections_per_client;
    l.keep_alive = std::chrono::seconds(c.keep_alive_seconds);
    l.request_read = std::chrono::seconds(c.read_timeout_seconds);
    l.write_stall = std::chrono::seconds(c.read_timeout_seconds);
    return l;
  }

  static void to_httplib(const Response& r, httplib::Response& out) {
    out.status = r.status;
    for (const auto& [k, v] : r.headers) out.set_header(k.c_str(), v);
    if (r.stream) {
      auto stream = r.stream;
      out.set_chunked_content_provider(r.content_type, [stream](size_t, httplib::DataSink& sink) {
        std::string chunk;
        bool more = stream(chunk);
        if (!chunk.empty() && !sink.write(chunk.data(), chunk.size())) return false;
        if (!more) sink.done();
        return true;
      });
    } else {
      out.set_content(r.body, r.content_type.c_str());
    }
  }

  // multipart/form-data bodies are read raw and split by the daemon (multipart.hpp):
  // httplib 0.11's reader refuses a body without a CRLF after the close delimiter, which
  // RFC 2046 allows and Node 18's fetch sends. Before routing, the request's
  // Content-Type moves to kRawMultipart (a client's own header of that name is dropped)
  // so that httplib hands over the bytes as they came.
  static constexpr const char* kRawMultipart = "X-Olivia-Multipart-Content-Type";
  static void absorb_multipart(httplib::Request& req) {
    req.headers.erase(kRawMultipart);
    const auto it = req.headers.find("Content-Type");  // httplib's header names are case-insensitive
    if (it == req.headers.end() || it->second.rfind("multipart/form-data", 0) != 0) return;
    std::string ct = it->second;
    req.headers.erase(it);
    req.headers.emplace(kRawMultipart, std::move(ct));
    req.headers.emplace("Content-Type", "application/octet-stream");
  }

  Request from_httplib(const httplib::Request& in) {
    Request r;
    r.method = in.method;
    r.path = in.path;
    r.remote_addr = in.remote_addr;
    r.local_addr = in.local_addr;
    for (const auto& [k, v] : in.params) r.query.emplace(k, v);
    for (const auto& [k, v] : in.headers) {
      std::string lower = k;
      std::transform(lower.begin(), lower.end(), lower.begin(),
                     [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
      if (lower == "content-type" && in.has_header(kRawMultipart)) continue;
      if (lower == "x-olivia-multipart-content-type") lower = "content-type";  // the original, moved aside
      r.headers.emplace(lower, v);
    }
    return r;
  }

  // Reads the body through the content reader, stopping at the size limit whatever
  // the transfer encoding. Returns false (and fills res) when the body is too large.
  bool read_body(const httplib::Request& in, const httplib::ContentReader& reader, Request& r,
                 Response& res) {
    const auto limit = static_cast<std::size_t>(config.max_body_bytes);
    std::size_t total = 0;
    bool too_large = false;
    auto count = [&](std::size_t n) {
      total += n;
      if (total > limit) too_large = true;
      return !too_large;
    };
    const bool multipart = in.has_header(kRawMultipart);
    const bool ok = reader([&](const char* data, size_t n) {
      if (!count(n)) return false;
      r.body.append(data, n);
      return true;
    });
    if (too_large) {
      res = error_response(413, "payload_too_large",
                           "request body exceeds " + std::to_string(limit) + " bytes (--max-body-bytes)");
      return false;
    }
    if (!ok && request_read_timed_out()) {
      res = error_response(408, "invalid_request",
                           "the request body was not received within " + std::to_string(config.read_timeout_seconds) +
                               " s (--read-timeout)");
      return false;
    }
    if (!ok) {
      res = error_response(400, "invalid_request", "could not read the request body");
      return false;
    }
    if (multipart) {
      const auto boundary = multipart_boundary(in.get_header_value(kRawMultipart));
      if (!boundary) {
        res = error_response(400, "invalid_request", "body: multipart/form-data without a valid boundary parameter");
        return false;
      }
      try {
        r.parts = parse_multipart(r.body, *boundary);
      } catch (const Error& e) {
        res = error_response(e.kind(), e.what());
        return false;
      }
      r.body.clear();
      r.body.shrink_to_fit();
    }
    return true;
  }

  static constexpr std::size_t kMaxHeaders = 100;

  void dispatch(const httplib::Request& in, httplib::Response& out, const httplib::ContentReader* reader) {
    Request r = from_httplib(in);
    Response res;
    // A request without Content-Length and not chunked has no body (RFC 9112 6.3).
    const bool has_body = in.has_header("Content-Length") || in.has_header("Transfer-Encoding");
    if (reader && in.has_header("Content-Length")) {
      // A declared length past the limit is refused without keeping any of it. Bodies
      // up to kDrainCap are read and discarded first (httplib skips them for us), so
      // the client, still sending, gets the 413 instead of a reset connection; past
      // that the connection is closed rather than tying up a worker.
      const auto declared = in.get_header_value("Content-Length");
      char* end = nullptr;
      const unsigned long long n = std::strtoull(declared.c_str(), &end, 10);
      const bool malformed = end == declared.c_str() || *end != '\0';
      if (malformed || n > static_cast<unsigned long long>(config.max_body_bytes)) {
        constexpr unsigned long long kDrainCap = 64ull << 20;
        const bool drain = !malformed && n <= std::max<unsigned long long>(
                                                 kDrainCap, 4ull * static_cast<unsigned long long>(config.max_body_bytes));
        if (drain) (*reader)([](const char*, size_t) { return true; });
        res = malformed ? error_response(400, "invalid_request", "bad Content-Length")
                        : error_response(413, "payload_too_large",
                                         "request body exceeds " + std::to_string(config.max_body_bytes) +
                                             " bytes (--max-body-bytes)");
        if (!drain) res.headers.emplace_back("Connection", "close");
        to_httplib(res, out);
        return;
      }
    }
    if (reader && has_body && !read_body(in, *reader, r, res)) {
      res.headers.emplace_back("Connection", "close");
      to_httplib(res, out);
      return;
    }
    res = app.handle(r);
    to_httplib(res, out);
  }

  void install() {
    auto plain = [this](const httplib::Request& in, httplib::Response& out) { dispatch(in, out, nullptr); };
    auto with_body = [this](const httplib::Request& in, httplib::Response& out,
                            const httplib::ContentReader& reader) { dispatch(in, out, &reader); };
    svr.Get(".*", plain);
    svr.Options(".*", plain);
    svr.Post(".*", with_body);
    svr.Put(".*", with_body);
    svr.Patch(".*", with_body);
    svr.Delete(".*", with_body);
    // httplib's own errors (bad request line, oversize headers, Content-Length past the
    // limit, unknown method) arrive here with an empty body: give them the error JSON.
    // Bodies our handlers wrote are never overwritten.
    svr.set_error_handler(httplib::Server::HandlerWithResponse(
        [](const httplib::Request& in, httplib::Response& out) {
      if (!out.body.empty()) return httplib::Server::HandlerResponse::Unhandled;
      std::string msg = out.status == 413 ? "request body too large"
                        : out.status == 414 ? "request URI too long"
                        : out.status == 404 ? "no route for " + in.method + " " + in.path
                                            : "bad request";
      auto r = error_response(out.status, "", msg);
      to_httplib(r, out);
      return httplib::Server::HandlerResponse::Handled;
    }));
    // httplib 0.11 caps each header line (8 KB) but not their number: a request with
    // thousands of headers is answered 431 and its connection closed before routing
    // (SECURITY.md: the headers are still read into memory first).
    svr.set_pre_routing_handler([](const httplib::Request& in, httplib::Response& out) {
      if (in.headers.size() <= kMaxHeaders) return httplib::Server::HandlerResponse::Unhandled;
      auto r = error_response(431, "invalid_request",
                              "too many header fields: " + std::to_string(in.headers.size()) + " (at most " +
                                  std::to_string(kMaxHeaders) + ")");
      r.headers.emplace_back("Connection", "close");
      to_httplib(r, out);
      return httplib::Server::HandlerResponse::Handled;
    });
    // Without this, httplib copies e.what() into an EXCEPTION_WHAT header.
    svr.set_exception_handler([](const httplib::Request&, httplib::Response& out, std::exception_ptr ep) {
      std::string detail;
      auto r = error_response_for_exception(ep, &detail);
      log_error("unhandled exception in HTTP layer", {{"detail", detail}});
      out.headers.clear();
      to_httplib(r, out);
    });
    svr.request_setup = absorb_multipart;
    svr.set_payload_max_length(static_cast<std::size_t>(config.max_body_bytes));
    // The Keep-Alive header's numbers; ConnectionServer enforces them (and the read
    // and write timeouts: limits_of).
    svr.set_keep_alive_timeout(config.keep_alive_seconds);
    svr.set_keep_alive_max_count(1000);
    svr.set_tcp_nodelay(true);
  }
};

HttpServer::HttpServer(App& app, const ServerConfig& config) : impl_(std::make_unique<Impl>(app, config)) {
  impl_->install();
}

HttpServer::~HttpServer() = default;

int HttpServer::bind() {
  const auto& c = impl_->config;
  if (c.port == 0) {
    int port = impl_->svr.bind_to_any_port(c.host);
    if (port <= 0) throw Error(ErrorKind::kIo, "cannot bind " + c.host + " on any port");
    impl_->svr.raise_backlog();
    return port;
  }
  if (!impl_->svr.bind_to_port(c.host, c.port)) {
    throw Error(ErrorKind::kIo, "cannot bind " + c.listen() + " (in use, or not an address of this host)");
  }
  impl_->svr.raise_backlog();
  return c.port;
}

void HttpServer::run() { impl_->svr.listen_after_bind(); }
void HttpServer::stop() { impl_->svr.stop(); }
bool HttpServer::running() const { return impl_->svr.is_running(); }

HttpClientResult http_post_json(const std::string& url, const std::string& body,
                                const std::vector<std::pair<std::string, std::string>>& headers, int timeout_s) {
  HttpClientResult out;
  // Split scheme://host[:port] from the path.
  const auto scheme_end = url.find("://");
  if (scheme_end == std::string::npos) {
    out.error = "not an http(s) URL";
    return out;
  }
  const auto path_start = url.find('/', scheme_end + 3);
  const std::string origin = path_start == std::string::npos ? url : url.substr(0, path_start);
  const std::string path = path_start == std::string::npos ? "/" : url.substr(path_start);
  try {
    httplib::Client cli(origin);
    if (!cli.is_valid()) {
      out.error = "unsupported URL (https needs an OpenSSL build of cpp-httplib)";
      return out;
    }
    cli.set_connection_timeout(std::min(timeout_s, 10), 0);
    cli.set_read_timeout(timeout_s, 0);
    cli.set_write_timeout(timeout_s, 0);
    httplib::Headers h;
    for (const auto& [k, v] : headers) h.emplace(k, v);
    auto res = cli.Post(path, h, body, "application/json");
    if (!res) {
      out.error = httplib::to_string(res.error());
      return out;
    }
    out.status = res->status;
    out.body = res->body;
  } catch (const std::exception& e) {
    out.error = e.what();
  }
  return out;
}

int run_daemon(const ServerConfig& config) {
  // Block the termination signals in every thread; one thread waits for them.
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
  ::signal(SIGPIPE, SIG_IGN);

  // Every open connection is a descriptor: raise the soft limit towards the hard one so
  // that --max-connections, not EMFILE, is what refuses a connection.
  if (rlimit rl{}; ::getrlimit(RLIMIT_NOFILE, &rl) == 0) {
    const rlim_t want = static_cast<rlim_t>(config.max_connections) + 512;
    if (rl.rlim_cur != RLIM_INFINITY && rl.rlim_cur < want) {
      rl.rlim_cur = rl.rlim_max == RLIM_INFINITY ? want : std::min(want, rl.rlim_max);
      ::setrlimit(RLIMIT_NOFILE, &rl);
    }
    if (::getrlimit(RLIMIT_NOFILE, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY &&
        rl.rlim_cur < static_cast<rlim_t>(config.max_connections) + 64) {
      log_warn("descriptor limit below --max-connections",
               {{"nofile", static_cast<long long>(rl.rlim_cur)}, {"max_connections", config.max_connections}});
    }
  }
  if (config.threads < config.plan_queue_depth + 2) {
    log_warn("--threads is at most --plan-queue: waiting plans wait for a worker, not in the plan queue",
             {{"threads", config.threads}, {"plan_queue", config.plan_queue_depth}});
  }

  App app(config);
  HttpServer http(app, config);
  const int port = http.bind();
  log_info("listening", {{"address", config.host}, {"port", port}, {"data", config.data_dir},
                         {"auth", app.auth().enabled() ? "tokens" : "none (loopback development)"},
                         {"host_check", !app.auth().enabled() || config.check_host ? "on" : "off"},
                         {"cross_site", app.auth().enabled() ? "not checked (tokens required)" : "refused"}});
  app.start_model_load();  // the server is up before the model loads

  std::thread signals([&] {
    int sig = 0;
    sigwait(&set, &sig);
    if (sig == 0) return;
    log_info("shutting down", {{"signal", sig == SIGTERM ? "SIGTERM" : "SIGINT"}, {"drain_seconds", config.drain_seconds}});
    app.begin_drain();
    std::this_thread::sleep_for(std::chrono::seconds(config.drain_seconds));
    http.stop();
  });
  http.run();  // returns after stop(), once the workers have finished in-flight requests
  // If run() ended for another reason, wake the signal thread so it can be joined.
  if (!app.draining()) {
    app.begin_drain();
    pthread_kill(signals.native_handle(), SIGTERM);
  }
  signals.join();
  app.wait_model_load();
  log_info("stopped");
  return 0;
}

}  // namespace olivia::server
