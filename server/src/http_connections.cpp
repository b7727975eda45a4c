// ConnectionServer: admission at accept, an epoll reactor for idle and half-received
// connections, a worker pool for complete requests (see http_connections.hpp).
//
// Ownership: every open connection lives in Impl::conns, keyed by an id that never
// repeats (epoll events carry the id, so an event for a closed connection whose fd number
// was reused finds nothing). A connection is in exactly one state: kParked (the reactor
// owns it and its buffer; it is armed in epoll, one-shot), kQueued/kWorking (a worker
// owns it; not armed), kLinger (answered and half-closed; the reactor discards what the
// client still sends until it closes, so the answer is not lost to a reset).
#include "olivia/server/http_types.hpp"
#include "olivia/server/log.hpp"

#include "http_connections.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/epoll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>
#include <unordered_map>
#include <vector>

namespace olivia::server {

namespace {

using Clock = std::chrono::steady_clock;
constexpr auto kNever = Clock::time_point::max();
constexpr auto kLinger = std::chrono::seconds(2);  // how long an answered, refused connection is drained
constexpr int kMaxLingering = 4096;                // past it, refused connections are closed at once
constexpr std::size_t kReadChunk = 64 << 10;

enum class State { kParked, kQueued, kWorking, kLinger };

struct Conn {
  std::uint64_t id = 0;
  int fd = -1;
  std::string ip;
  int port = 0;
  bool counted = false;            // counts toward the caps (refused ones do not)
  State state = State::kParked;
  std::string buf;                 // received, not yet consumed: buf[off..]
  std::size_t off = 0;
  std::size_t header_scan = 0;     // where the search for the blank line resumes
  Clock::time_point idle_until = kNever;     // parked with no bytes: closed after
  Clock::time_point read_deadline = kNever;  // a request's first byte + request_read
  Clock::time_point linger_until = kNever;
  std::size_t served = 0;          // requests answered on this connection
  bool eof = false;                // the client has closed its side
};

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

// The value of header `name` (lower case) in a header block, or "" when absent.
std::string header_value(const std::string& block_lower, const std::string& name) {
  const std::string key = "\r\n" + name + ":";
  const auto at = block_lower.find(key);
  if (at == std::string::npos) return "";
  auto b = at + key.size();
  auto e = block_lower.find("\r\n", b);
  while (b < e && (block_lower[b] == ' ' || block_lower[b] == '\t')) ++b;
  while (e > b && (block_lower[e - 1] == ' ' || block_lower[e - 1] == '\t')) --e;
  return block_lower.substr(b, e - b);
}

const char* reason(int status) {
  switch (status) {
    case 408: return "Request Timeout";
    case 503: return "Service Unavailable";
    default: return "Error";
  }
}

// A complete HTTP/1.1 answer in the API's error format, closing the connection.
std::string raw_error(int status, const std::string& message) {
  const auto r = error_response(status, "", message);
  std::string out = "HTTP/1.1 " + std::to_string(status) + " " + reason(status) + "\r\n";
  out += "Content-Type: " + r.content_type + "\r\n";
  out += "Content-Length: " + std::to_string(r.body.size()) + "\r\n";
  for (const auto& [k, v] : r.headers) out += k + ": " + v + "\r\n";
  out += "Connection: close\r\n\r\n";
  out += r.body;
  return out;
}

// Best effort on a non-blocking socket: the answer is small and the send buffer empty.
void send_now(int fd, const std::string& bytes) {
  std::size_t off = 0;
  while (off < bytes.size()) {
    const auto n = ::send(fd, bytes.data() + off, bytes.size() - off, MSG_NOSIGNAL);
    if (n > 0) {
      off += static_cast<std::size_t>(n);
    } else if (n < 0 && errno == EINTR) {
      continue;
    } else {
      break;
    }
  }
}

// The address and port of a socket's end: getpeername (remote) or getsockname (local).
// False (ip empty, port 0) when the call fails or the family is not IPv4/IPv6.
bool endpoint(int fd, bool remote, std::string& ip, int& port) {
  sockaddr_storage ss{};
  socklen_t len = sizeof ss;
  ip.clear();
  port = 0;
  const int r = remote ? ::getpeername(fd, reinterpret_cast<sockaddr*>(&ss), &len)
                       : ::getsockname(fd, reinterpret_cast<sockaddr*>(&ss), &len);
  if (r != 0) return false;
  char host[INET6_ADDRSTRLEN] = {0};
  if (ss.ss_family == AF_INET) {
    const auto* a = reinterpret_cast<const sockaddr_in*>(&ss);
    ::inet_ntop(AF_INET, &a->sin_addr, host, sizeof host);
    port = ntohs(a->sin_port);
  } else if (ss.ss_family == AF_INET6) {
    const auto* a = reinterpret_cast<const sockaddr_in6*>(&ss);
    ::inet_ntop(AF_INET6, &a->sin6_addr, host, sizeof host);
    port = ntohs(a->sin6_port);
  } else {
    return false;
  }
  ip = host;
  return true;
}

int poll_ms(Clock::time_point until) {
  if (until == kNever) return -1;
  // Rounded up: poll must not wake before the deadline (then the read would fail as a
  // timeout that the deadline check does not see, and the client get 400, not 408).
  const auto left = std::chrono::ceil<std::chrono::milliseconds>(until - Clock::now()).count();
  return left <= 0 ? 0 : static_cast<int>(std::min<long long>(left, 1 << 30));
}

}  // namespace

struct ConnectionServer::Impl {
  ConnectionServer& server;
  const ConnectionLimits limits;

  mutable std::mutex mu;
  std::unordered_map<std::uint64_t, std::unique_ptr<Conn>> conns;
  std::unordered_map<std::string, int> per_client;
  int open = 0;       // counted connections
  int lingering = 0;
  std::uint64_t next_id = 1;
  bool stopping = false;
  std::deque<Conn*> ready;  // complete requests, oldest first
  std::condition_variable ready_cv;

  int epfd = -1;
  int wakefd = -1;
  std::thread reactor;
  std::vector<std::thread> workers;
  std::atomic<bool> reactor_stop{false};
  bool started = false;

  // Refusals are logged at most once a second, with how many there were.
  std::atomic<long long> refused{0};
  std::atomic<long long> last_refusal_log_ms{0};

  Impl(ConnectionServer& s, ConnectionLimits l) : server(s), limits(l) {}

  // ---- life cycle (httplib's listen_internal: new_task_queue at start, shutdown at end) ----

  void start() {
    std::lock_guard lock(mu);
    if (started) return;
    started = true;
    stopping = false;
    reactor_stop = false;
    epfd = ::epoll_create1(EPOLL_CLOEXEC);
    wakefd = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
    epoll_event ev{};
    ev.events = EPOLLIN;
    ev.data.u64 = 0;
    ::epoll_ctl(epfd, EPOLL_CTL_ADD, wakefd, &ev);
    reactor = std::thread([this] { reactor_loop(); });
    for (int i = 0; i < std::max(1, limits.workers); ++i) workers.emplace_back([this] { worker_loop(); });
  }

  // In-flight and already received requests are answered (closing their connections),
  // then every other connection is closed.
  void shutdown() {
    {
      std::lock_guard lock(mu);
      if (!started) return;
      stopping = true;
    }
    ready_cv.notify_all();
    for (auto& t : workers) t.join();
    workers.clear();
    reactor_stop = true;
    wake();
    reactor.join();
    std::lock_guard lock(mu);
    for (auto& [id, c] : conns) ::close(c->fd);
    conns.clear();
    per_client.clear();
    open = lingering = 0;
    ::close(epfd);
    ::close(wakefd);
    epfd = wakefd = -1;
    started = false;
  }

  void wake() const {
    const std::uint64_t one = 1;
    [[maybe_unused]] auto n = ::write(wakefd, &one, sizeof one);
  }

  // ---- admission (accept thread) ----

  void admit(int fd) {
    std::string ip;
    int port = 0;
    if (!endpoint(fd, /*remote=*/true, ip, port)) ip = "?";
    const int flags = ::fcntl(fd, F_GETFL, 0);
    ::fcntl(fd, F_SETFL, flags | O_NONBLOCK);
    const int yes = 1;
    ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &yes, sizeof yes);

    auto c = std::make_unique<Conn>();
    c->fd = fd;
    c->ip = ip;
    c->port = port;
    std::string refusal;
    std::unique_lock lock(mu);
    if (stopping) {
      lock.unlock();
      ::close(fd);
      return;
    }
    if (open >= limits.max_connections) {
      refusal = "too many open connections (--max-connections " + std::to_string(limits.max_connections) +
                "); retry shortly";
    } else if (per_client[ip] >= limits.max_per_client) {
      refusal = "too many open connections from " + ip + " (--max-connections-per-client " +
                std::to_string(limits.max_per_client) + "); retry shortly";
    }
    if (!refusal.empty()) {
      if (per_client[ip] == 0) per_client.erase(ip);
      if (lingering >= kMaxLingering) {
        lock.unlock();
        send_now(fd, raw_error(503, refusal));
        ::close(fd);
      } else {
        send_now(fd, raw_error(503, refusal));
        ::shutdown(fd, SHUT_WR);
        c->state = State::kLinger;
        c->linger_until = Clock::now() + kLinger;
        ++lingering;
        insert_and_arm(std::move(c));
        lock.unlock();
      }
      note_refusal(refusal);
      return;
    }
    c->counted = true;
    ++open;
    ++per_client[ip];
    c->state = State::kParked;
    c->idle_until = Clock::now() + limits.keep_alive;
    insert_and_arm(std::move(c));
  }

  void note_refusal(const std::string& why) {
    const auto n = ++refused;
    const long long now_ms =
        std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now().time_since_epoch()).count();
    auto last = last_refusal_log_ms.load();
    if (now_ms - last >= 1000 && last_refusal_log_ms.compare_exchange_strong(last, now_ms)) {
      log_warn("connection refused", {{"reason", why}, {"refused_total", n}});
    }
  }

  // Under mu.
  void insert_and_arm(std::unique_ptr<Conn> c) {
    c->id = next_id++;
    Conn* raw = c.get();
    conns.emplace(raw->id, std::move(c));
    epoll_event ev{};
    ev.events = EPOLLIN | EPOLLONESHOT;
    ev.data.u64 = raw->id;
    ::epoll_ctl(epfd, EPOLL_CTL_ADD, raw->fd, &ev);
  }

  void rearm(const Conn& c) const {
    epoll_event ev{};
    ev.events = EPOLLIN | EPOLLONESHOT;
    ev.data.u64 = c.id;
    ::epoll_ctl(epfd, EPOLL_CTL_MOD, c.fd, &ev);
  }

  // Under mu. Closes the socket and forgets the connection.
  void close_locked(Conn* c) {
    if (c->counted) {
      --open;
      if (auto it = per_client.find(c->ip); it != per_client.end() && --it->second <= 0) per_client.erase(it);
    }
    if (c->state == State::kLinger) --lingering;
    ::close(c->fd);
    conns.erase(c->id);
  }

  // Under mu: answer (408) and drain instead of a plain close.
  void refuse_and_linger_locked(Conn* c, int status, const std::string& message) {
    send_now(c->fd, raw_error(status, message));
    ::shutdown(c->fd, SHUT_WR);
    if (c->counted) {
      --open;
      if (auto it = per_client.find(c->ip); it != per_client.end() && --it->second <= 0) per_client.erase(it);
      c->counted = false;
    }
    if (lingering >= kMaxLingering) {
      ::close(c->fd);
      conns.erase(c->id);
      return;
    }
    ++lingering;
    c->state = State::kLinger;
    c->buf.clear();
    c->buf.shrink_to_fit();
    c->off = 0;
    c->linger_until = Clock::now() + kLinger;
    rearm(*c);
  }

  // ---- is a request complete enough for a worker? ----

  // True when the buffered bytes hold a request's headers and (for a Content-Length
  // body up to the prebuffer limit) its body, or more header bytes than the reactor
  // buffers. Chunked bodies, Expect: 100-continue and large bodies are read by the
  // worker, under the same deadline.
  bool ready_for_worker(Conn& c) const {
    const std::size_t avail = c.buf.size() - c.off;
    if (avail == 0) return false;
    // Blank lines before a request line are allowed (RFC 9112 2.2); httplib skips none,
    // but a lone CRLF must not count as the end of headers.
    const std::size_t from = std::max(c.off, c.header_scan >= 3 ? c.header_scan - 3 : c.off);
    const auto end = c.buf.find("\r\n\r\n", from);
    if (end == std::string::npos) {
      c.header_scan = c.buf.size();
      return avail >= limits.prebuffer_header_bytes;
    }
    const std::size_t body_at = end + 4;
    const std::string head = lower(c.buf.substr(c.off, body_at - c.off));
    if (!header_value(head, "transfer-encoding").empty() || !header_value(head, "expect").empty()) return true;
    const std::string cl = header_value(head, "content-length");
    if (cl.empty()) return true;
    char* e = nullptr;
    const unsigned long long n = std::strtoull(cl.c_str(), &e, 10);
    if (e == cl.c_str() || *e != '\0' || n > limits.prebuffer_body_bytes) return true;
    return c.buf.size() - body_at >= n || c.eof;
  }

  // ---- reactor ----

  void reactor_loop() {
    std::vector<epoll_event> events(256);
    auto next_sweep = Clock::now();
    while (!reactor_stop) {
      const int n = ::epoll_wait(epfd, events.data(), static_cast<int>(events.size()), 50);
      for (int i = 0; i < n; ++i) {
        if (events[static_cast<std::size_t>(i)].data.u64 == 0) {
          std::uint64_t v;
          while (::read(wakefd, &v, sizeof v) > 0) {}
          continue;
        }
        on_readable(events[static_cast<std::size_t>(i)].data.u64);
      }
      if (Clock::now() >= next_sweep) {
        sweep();
        next_sweep = Clock::now() + std::chrono::milliseconds(50);
      }
    }
  }

  // Reads what the client sent (without holding mu: a parked connection is the
  // reactor's alone), then decides under mu.
  void on_readable(std::uint64_t id) {
    Conn* c = nullptr;
    {
      std::lock_guard lock(mu);
      auto it = conns.find(id);
      if (it == conns.end()) return;
      c = it->second.get();
      if (c->state != State::kParked && c->state != State::kLinger) return;
    }
    char tmp[kReadChunk];
    bool closed = false;
    const bool linger = c->state == State::kLinger;
    const std::size_t cap = limits.prebuffer_header_bytes + limits.prebuffer_body_bytes;
    for (;;) {
      const auto got = ::recv(c->fd, tmp, sizeof tmp, 0);
      if (got > 0) {
        if (linger) continue;
        if (c->buf.size() == c->off) {
          c->buf.clear();
          c->off = c->header_scan = 0;
          c->read_deadline = Clock::now() + limits.request_read;
        }
        c->buf.append(tmp, static_cast<std::size_t>(got));
        if (c->buf.size() - c->off >= cap) break;
        continue;
      }
      if (got == 0) {
        closed = true;
      } else if (errno == EINTR) {
        continue;
      } else if (errno != EAGAIN && errno != EWOULDBLOCK) {
        closed = true;
      }
      break;
    }
    std::unique_lock lock(mu);
    if (linger) {
      if (closed || stopping) close_locked(c);
      else rearm(*c);
      return;
    }
    c->eof = c->eof || closed;
    if (stopping) {
      close_locked(c);
      return;
    }
    if (ready_for_worker(*c)) {
      enqueue_locked(c);
      lock.unlock();
      ready_cv.notify_one();
      return;
    }
    if (closed) {
      close_locked(c);
      return;
    }
    rearm(*c);
  }

  // Idle connections past keep-alive are closed; half-received requests past their
  // deadline get a 408; drained refusals are closed.
  void sweep() {
    const auto now = Clock::now();
    std::lock_guard lock(mu);
    std::vector<Conn*> idle, late, done;
    for (auto& [id, c] : conns) {
      if (c->state == State::kLinger) {
        if (now >= c->linger_until || stopping) done.push_back(c.get());
      } else if (c->state == State::kParked) {
        const bool empty = c->buf.size() == c->off;
        if (stopping || (empty && now >= c->idle_until)) idle.push_back(c.get());
        else if (!empty && now >= c->read_deadline) late.push_back(c.get());
      }
    }
    for (auto* c : idle) close_locked(c);
    for (auto* c : done) close_locked(c);
    for (auto* c : late) {
      refuse_and_linger_locked(c, 408, "the request was not received within --read-timeout " +
                                           std::to_string(limits.request_read.count() / 1000) + " s");
    }
  }

  // ---- workers ----

  void enqueue_locked(Conn* c) {
    c->state = State::kQueued;
    ready.push_back(c);
  }

  void worker_loop() {
    for (;;) {
      Conn* c = nullptr;
      bool closing = false;
      {
        std::unique_lock lock(mu);
        ready_cv.wait(lock, [&] { return stopping || !ready.empty(); });
        if (ready.empty()) return;  // stopping, nothing left to answer
        c = ready.front();
        ready.pop_front();
        c->state = State::kWorking;
        closing = stopping;
      }
      serve(*c, closing);
    }
  }

  void serve(Conn& c, bool closing);
};

namespace {

thread_local bool tl_read_timed_out = false;

// httplib::Stream over a connection's buffer and socket: buffered bytes first, then
// the socket, every read bounded by the request's total deadline.
class ConnStream final : public httplib::Stream {
 public:
  ConnStream(Conn& c, const ConnectionLimits& l) : c_(c), l_(l) {
    if (c_.read_deadline == kNever) c_.read_deadline = Clock::now() + l_.request_read;
    tl_read_timed_out = false;
  }

  bool is_readable() const override { return c_.off < c_.buf.size() || wait(POLLIN, c_.read_deadline); }
  bool is_writable() const override { return wait(POLLOUT, Clock::now() + l_.write_stall); }

  ssize_t read(char* ptr, size_t size) override {
    if (c_.off == c_.buf.size()) {
      c_.buf.clear();
      c_.off = 0;
      if (c_.eof) return 0;
      if (!wait(POLLIN, c_.read_deadline)) {
        timed_out_ = tl_read_timed_out = Clock::now() >= c_.read_deadline;
        return -1;
      }
      c_.buf.resize(kReadChunk);
      ssize_t n;
      do {
        n = ::recv(c_.fd, c_.buf.data(), kReadChunk, 0);
      } while (n < 0 && errno == EINTR);
      c_.buf.resize(n > 0 ? static_cast<std::size_t>(n) : 0);
      if (n == 0) c_.eof = true;
      if (n <= 0) return n == 0 ? 0 : -1;
    }
    const std::size_t k = std::min(size, c_.buf.size() - c_.off);
    std::memcpy(ptr, c_.buf.data() + c_.off, k);
    c_.off += k;
    return static_cast<ssize_t>(k);
  }

  ssize_t write(const char* ptr, size_t size) override {
    // httplib writes a response's status line and headers in one call.
    const std::string_view out(ptr, size);
    if (out.rfind("HTTP/1.", 0) == 0) {
      const auto end = out.find("\r\n\r\n");
      const auto head = end == std::string_view::npos ? out : out.substr(0, end + 2);
      if (head.find("\r\nConnection: close\r\n") != std::string_view::npos) close_after_ = true;
    }
    std::size_t off = 0;
    while (off < size) {
      const auto n = ::send(c_.fd, ptr + off, size - off, MSG_NOSIGNAL);
      if (n > 0) {
        off += static_cast<std::size_t>(n);
      } else if (n < 0 && errno == EINTR) {
        continue;
      } else if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
        if (!wait(POLLOUT, Clock::now() + l_.write_stall)) return -1;
      } else {
        return -1;
      }
    }
    return static_cast<ssize_t>(size);
  }

  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    ip = c_.ip;
    port = c_.port;
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    endpoint(c_.fd, /*remote=*/false, ip, port);
  }
  socket_t socket() const override { return c_.fd; }

  // The answer said "Connection: close", or a read ran past the deadline.
  bool must_close() const { return close_after_ || timed_out_; }

 private:
  bool wait(short what, Clock::time_point until) const {
    pollfd p{c_.fd, what, 0};
    for (;;) {
      const int r = ::poll(&p, 1, poll_ms(until));
      if (r > 0) return (p.revents & (what | POLLHUP | POLLERR)) != 0;
      if (r == 0) {
        if (until != kNever && Clock::now() < until) continue;  // woke early: wait the rest
        return false;
      }
      if (errno != EINTR) return false;
    }
  }

  Conn& c_;
  const ConnectionLimits& l_;
  bool close_after_ = false;
  bool timed_out_ = false;
};

}  // namespace

void ConnectionServer::Impl::serve(Conn& c, bool closing) {
  ConnStream strm(c, limits);
  bool connection_closed = false;
  ++c.served;
  const bool last = closing || c.served >= server.keep_alive_max_count_;
  const bool ok = server.process_request(strm, last, connection_closed, server.request_setup);
  // Keep what the client sent after this request (pipelining); drop what was read.
  c.buf.erase(0, c.off);
  c.off = 0;
  c.header_scan = 0;
  if (c.buf.capacity() > 2 * kReadChunk && c.buf.size() < kReadChunk) c.buf.shrink_to_fit();
  c.read_deadline = c.buf.empty() ? kNever : Clock::now() + limits.request_read;
  std::unique_lock lock(mu);
  if (!ok || connection_closed || last || strm.must_close() || stopping || (c.eof && c.buf.empty())) {
    close_locked(&c);
    return;
  }
  if (ready_for_worker(c)) {  // a pipelined request: to the back of the queue
    enqueue_locked(&c);
    lock.unlock();
    ready_cv.notify_one();
    return;
  }
  c.state = State::kParked;
  c.idle_until = Clock::now() + limits.keep_alive;
  rearm(c);
}

namespace {

// httplib's accept loop hands each socket to its task queue; this one runs the hand-off
// at once (admission is a few system calls) and stops the reactor and workers at the end.
class InlineQueue final : public httplib::TaskQueue {
 public:
  explicit InlineQueue(ConnectionServer::Impl& impl) : impl_(impl) {}
  void enqueue(std::function<void()> fn) override { fn(); }
  void shutdown() override { impl_.shutdown(); }

 private:
  ConnectionServer::Impl& impl_;
};

}  // namespace

bool request_read_timed_out() { return tl_read_timed_out; }

ConnectionServer::ConnectionServer(ConnectionLimits limits) : impl_(std::make_unique<Impl>(*this, limits)) {
  new_task_queue = [this] {
    impl_->start();
    return new InlineQueue(*impl_);
  };
  // SO_REUSEADDR (restart while old connections sit in TIME_WAIT) and nothing else:
  // httplib's default sets SO_REUSEPORT, which lets a second daemon bind the same port.
  set_socket_options([](socket_t sock) {
    const int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  });
}

ConnectionServer::~ConnectionServer() { impl_->shutdown(); }

void ConnectionServer::raise_backlog() {
  const socket_t s = svr_sock_;
  if (s != INVALID_SOCKET) ::listen(s, SOMAXCONN);
}

int ConnectionServer::open_connections() const {
  std::lock_guard lock(impl_->mu);
  return impl_->open;
}

bool ConnectionServer::process_and_close_socket(socket_t sock) {
  impl_->admit(sock);
  return true;
}

}  // namespace olivia::server
