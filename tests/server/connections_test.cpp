// Connection handling of the real oliviad (server/src/http_connections.cpp), on
// loopback: many keep-alive robots at 5 Hz with far fewer workers all get their plans;
// offered more plans than the cores compute, every robot still gets answers (plans or
// fast 429s), none starves; slow-header and slow-body clients hold no worker and are
// cut off at the request deadline; past the connection caps a new connection gets a
// fast 503 with Retry-After; idle keep-alive connections are closed; a second daemon
// cannot bind the first one's port. Each test runs a few seconds. The bounds are
// generous (they catch a starved robot waiting 15 s, not a slow machine).
#include "daemon_helpers.hpp"
#include "process.hpp"
#include "raw_socket.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>
#include <httplib.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

namespace {

using nlohmann::json;
using olivia::test::ChildProcess;
using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;
using std::chrono::seconds;

std::string oliviad() { return (olivia::test::binary_dir() / "server" / "oliviad").string(); }

double ms_since(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }

// One oliviad on loopback (no tokens: loopback development mode), the bundled default
// model. A thread drains its stderr: one log line per request would fill the pipe.
class Daemon {
 public:
  explicit Daemon(const std::vector<std::string>& extra, const std::string& listen = "127.0.0.1:0") {
    std::vector<std::string> args = {"--listen", listen, "--data", (dir_ / "var").string()};
    args.insert(args.end(), extra.begin(), extra.end());
    proc_ = std::make_unique<ChildProcess>(oliviad(), args);
    const auto line = proc_->wait_for_line("\"listening\"", seconds(60));
    if (line.empty()) throw std::runtime_error("oliviad did not start: " + proc_->output());
    port_ = json::parse(line)["port"].get<int>();
    drain_ = std::thread([this] {
      while (!stop_drain_) proc_->wait_for_line("\n", milliseconds(50));
    });
    httplib::Client c("127.0.0.1", port_);
    c.set_read_timeout(5, 0);
    const auto deadline = Clock::now() + seconds(90);
    while (Clock::now() < deadline) {
      if (auto r = c.Get("/readyz"); r && r->status == 200) return;
      std::this_thread::sleep_for(milliseconds(50));
    }
    throw std::runtime_error("oliviad did not become ready");
  }
  ~Daemon() {
    stop_drain_ = true;
    if (drain_.joinable()) drain_.join();
    proc_->signal(SIGTERM);
    proc_->wait(seconds(20));
  }
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;
  int port() const { return port_; }
  // Everything the daemon logged so far (stops the drain: for failure messages, last).
  std::string log() {
    stop_drain_ = true;
    if (drain_.joinable()) drain_.join();
    proc_->wait_for_line("\n", milliseconds(200));
    return proc_->output();
  }

 private:
  olivia::test::TempDir dir_{"olivia-conn"};
  std::unique_ptr<ChildProcess> proc_;
  int port_ = 0;
  std::thread drain_;
  std::atomic<bool> stop_drain_{false};
};

using olivia::test::connect_loopback;
using olivia::test::send_all;

// Reads until the server closes or `quiet` passes without a byte; `closed` says which.
std::string read_until_quiet(int fd, milliseconds quiet, bool* closed = nullptr) {
  std::string out;
  char buf[4096];
  if (closed) *closed = false;
  for (;;) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(quiet.count())) <= 0) return out;
    const auto n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) {
      if (closed) *closed = true;
      return out;
    }
    out.append(buf, static_cast<std::size_t>(n));
  }
}

// What one robot saw: statuses and latencies of its plans.
struct RobotLog {
  int sent = 0, planned = 0, refused = 0, other = 0;
  bool refusal_without_retry_after = false;
  double max_ms = 0;
};

// A robot on one keep-alive connection, planning every `period` for `duration`
// (sends the next plan at once when an answer came late, as a control loop would).
RobotLog run_robot(int port, int id, milliseconds period, milliseconds duration) {
  RobotLog log;
  httplib::Client c("127.0.0.1", port);
  c.set_keep_alive(true);
  c.set_read_timeout(30, 0);
  c.set_connection_timeout(10, 0);
  const std::string body = olivia::test::plan_body(static_cast<std::uint64_t>(id), /*store=*/false).dump();
  const auto start = Clock::now();
  auto next = start;
  while (Clock::now() - start < duration) {
    std::this_thread::sleep_until(next);
    next += period;
    const auto t = Clock::now();
    auto r = c.Post("/v1/plan", body, "application/json");
    ++log.sent;
    log.max_ms = std::max(log.max_ms, ms_since(t));
    if (!r) {
      ++log.other;
      continue;
    }
    if (r->status == 200) {
      ++log.planned;
    } else if (r->status == 429 || r->status == 503) {
      ++log.refused;
      if (r->get_header_value("Retry-After").empty()) log.refusal_without_retry_after = true;
    } else {
      ++log.other;
    }
  }
  return log;
}

// The CPU one plan costs on this build and machine now (median of 5 sequential plans,
// ms). The fleet tests below offer a fixed plan rate; a sanitizer build plans 10-20x
// slower, where that rate exceeds the cores and the tests would measure the CPU, not
// the connection handling. They skip there (saying so); the other tests here still run.
double plan_cost_ms(int port) {
  httplib::Client c("127.0.0.1", port);
  c.set_read_timeout(30, 0);
  const std::string body = olivia::test::plan_body(99, /*store=*/false).dump();
  std::vector<double> ms;
  for (int i = 0; i < 6; ++i) {
    const auto t = Clock::now();
    auto r = c.Post("/v1/plan", body, "application/json");
    if (i > 0 && r && r->status == 200) ms.push_back(ms_since(t));  // the first one warms up
  }
  if (ms.empty()) return 1e9;
  std::sort(ms.begin(), ms.end());
  return ms[ms.size() / 2];
}

std::vector<RobotLog> run_fleet(int port, int robots, milliseconds period, milliseconds duration) {
  std::vector<RobotLog> logs(static_cast<std::size_t>(robots));
  std::vector<std::thread> threads;
  for (int i = 0; i < robots; ++i) {
    threads.emplace_back([&, i] { logs[static_cast<std::size_t>(i)] = run_robot(port, i, period, duration); });
  }
  for (auto& t : threads) t.join();
  return logs;
}

// The old failure: 8 workers, and a worker stays with its keep-alive connection while
// it is idle, so robots 9..24 got one plan after a 15 s wait. Now every robot gets
// every plan (120 plans/s is a third of what two cores serve).
TEST(Connections, ManyKeepAliveRobotsAt5HzWithFewWorkersAllGetTheirPlans) {
  Daemon d({"--threads", "8"});
  const int robots = 24;
  // 120 plans/s: well within two cores at the release build's few ms a plan.
  if (const double ms = plan_cost_ms(d.port()); ms > 12.0) {
    GTEST_SKIP() << "a plan costs " << ms << " ms here (a sanitizer build?): 120 plans/s would exceed the cores";
  }
  const auto logs = run_fleet(d.port(), robots, milliseconds(200), seconds(4));
  for (int i = 0; i < robots; ++i) {
    const auto& l = logs[static_cast<std::size_t>(i)];
    SCOPED_TRACE("robot " + std::to_string(i));
    EXPECT_GE(l.sent, 15);  // no answer held it back for long
    EXPECT_EQ(l.other, 0);
    EXPECT_FALSE(l.refusal_without_retry_after);
    EXPECT_GE(l.planned, l.sent * 9 / 10);
    EXPECT_LT(l.max_ms, 3000.0);
  }
}

// Offered about three times what one plan worker computes: the excess is refused fast
// (429 with Retry-After) and every robot gets plans; no connection starves.
TEST(Connections, OverloadIsAnsweredFastAndNoRobotStarves) {
  Daemon d({"--threads", "16", "--plan-workers", "1", "--plan-queue", "4"});
  const int robots = 32;
  // Every robot must win a slot among ~3 s / plan cost grants: hundreds at a few ms.
  if (const double ms = plan_cost_ms(d.port()); ms > 15.0) {
    GTEST_SKIP() << "a plan costs " << ms << " ms here (a sanitizer build?): too few grants in 3 s for 32 robots";
  }
  const auto logs = run_fleet(d.port(), robots, milliseconds(40), seconds(3));
  int planned = 0, refused = 0;
  for (int i = 0; i < robots; ++i) {
    const auto& l = logs[static_cast<std::size_t>(i)];
    SCOPED_TRACE("robot " + std::to_string(i));
    EXPECT_EQ(l.other, 0);
    EXPECT_FALSE(l.refusal_without_retry_after);
    EXPECT_GE(l.planned, 1);         // every robot got plans
    EXPECT_GE(l.sent, 10);           // and answers kept coming
    EXPECT_LT(l.max_ms, 5000.0);     // the gate waits at most 2 s, then 429
    planned += l.planned;
    refused += l.refused;
  }
  EXPECT_GT(refused, 0) << "the load did not exceed the plan queue; the test proves nothing";
  EXPECT_GT(planned, 0);
}

// Slowloris: 16 connections send a request line, then one header byte every 200 ms
// (each byte would restart a per-read timeout), one sends a body that slowly and one a
// chunked body (read by a worker, not the reactor); with 4 workers. Robots and /healthz are answered meanwhile; the slow clients get a 408 and
// are closed once --read-timeout (2 s) has passed since their first byte.
TEST(Connections, SlowClientsHoldNoWorkerAndAreCutOffAtTheDeadline) {
  Daemon d({"--threads", "4", "--read-timeout", "2"});
  struct Slow {
    int fd;
    bool cut = false;
    double cut_after_ms = 0;
    std::string got;
  };
  std::vector<Slow> slow;
  const auto start = Clock::now();
  for (int i = 0; i < 16; ++i) {
    const int fd = connect_loopback(d.port());
    ASSERT_GE(fd, 0);
    ASSERT_TRUE(send_all(fd, "POST /v1/plan HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: "));
    slow.push_back({fd});
  }
  {  // a slow body: complete headers, then a byte at a time
    const int fd = connect_loopback(d.port());
    ASSERT_GE(fd, 0);
    ASSERT_TRUE(send_all(fd, "POST /v1/plan HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                             "Content-Length: 5000\r\n\r\n{"));
    slow.push_back({fd});
  }
  {  // a slow chunked body: a worker reads it, under the same deadline
    const int fd = connect_loopback(d.port());
    ASSERT_GE(fd, 0);
    ASSERT_TRUE(send_all(fd, "POST /v1/plan HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                             "Transfer-Encoding: chunked\r\n\r\nfff\r\n{"));  // the drip stays inside this chunk
    slow.push_back({fd});
  }
  std::atomic<bool> stop{false};
  std::thread dripper([&] {
    while (!stop) {
      for (auto& s : slow) {
        if (s.cut) continue;
        pollfd p{s.fd, POLLIN, 0};
        if (::poll(&p, 1, 0) > 0) {  // the server answered or closed
          bool closed = false;
          s.got += read_until_quiet(s.fd, milliseconds(200), &closed);
          if (closed) {
            s.cut = true;
            s.cut_after_ms = ms_since(start);
          }
          continue;
        }
        send_all(s.fd, "a");
      }
      std::this_thread::sleep_for(milliseconds(200));
    }
  });
  // Meanwhile: 4 robots at 5 Hz for 3 s, and /healthz.
  std::thread robots_thread;
  std::vector<RobotLog> logs;
  robots_thread = std::thread([&] { logs = run_fleet(d.port(), 4, milliseconds(200), seconds(3)); });
  httplib::Client h("127.0.0.1", d.port());
  h.set_read_timeout(10, 0);
  double worst_health_ms = 0;
  for (int i = 0; i < 10; ++i) {
    const auto t = Clock::now();
    auto r = h.Get("/healthz");
    worst_health_ms = std::max(worst_health_ms, ms_since(t));
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200);
    std::this_thread::sleep_for(milliseconds(250));
  }
  robots_thread.join();
  // Give the deadline (2 s from the first byte) and the answers time, then stop.
  while (ms_since(start) < 8000 &&
         std::any_of(slow.begin(), slow.end(), [](const Slow& s) { return !s.cut; })) {
    std::this_thread::sleep_for(milliseconds(100));
  }
  stop = true;
  dripper.join();
  EXPECT_LT(worst_health_ms, 2000.0);
  for (const auto& l : logs) {
    EXPECT_EQ(l.other, 0);
    EXPECT_GE(l.planned, l.sent * 9 / 10);
    EXPECT_LT(l.max_ms, 2000.0);
  }
  for (std::size_t i = 0; i < slow.size(); ++i) {
    SCOPED_TRACE("slow client " + std::to_string(i));
    EXPECT_TRUE(slow[i].cut) << "still open after 8 s";
    EXPECT_NE(slow[i].got.find("HTTP/1.1 408"), std::string::npos) << slow[i].got.substr(0, 200);
    EXPECT_GE(slow[i].cut_after_ms, 1500.0);  // not before its deadline
    EXPECT_LT(slow[i].cut_after_ms, 6000.0);
    ::close(slow[i].fd);
  }
}

// --max-connections-per-client 4, --max-connections 6: the fifth connection from
// 127.0.0.1 and the seventh in all (from 127.0.0.3) get a 503 with Retry-After and the
// error JSON at once; after one closes, a new connection is served.
TEST(Connections, PastTheConnectionCapsANewConnectionGetsAFast503) {
  Daemon d({"--max-connections", "6", "--max-connections-per-client", "4", "--keep-alive", "30"});
  // A connection that the daemon admitted (it answered a request on it). Until the
  // daemon has seen the readiness probe's connection close, that one still counts.
  auto hold = [&](const char* source) {
    for (int attempt = 0; attempt < 50; ++attempt) {
      const int fd = connect_loopback(d.port(), source);
      if (fd >= 0 && send_all(fd, "GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n") &&
          read_until_quiet(fd, milliseconds(300)).rfind("HTTP/1.1 200", 0) == 0) {
        return fd;
      }
      if (fd >= 0) ::close(fd);
      std::this_thread::sleep_for(milliseconds(100));
    }
    return -1;
  };
  std::vector<int> held;
  for (int i = 0; i < 4; ++i) held.push_back(hold(nullptr));
  held.push_back(hold("127.0.0.2"));
  for (int fd : held) ASSERT_GE(fd, 0);  // 5 open, 4 of them from 127.0.0.1
  auto refused = [&](const char* source) {
    const int fd = connect_loopback(d.port(), source);
    EXPECT_GE(fd, 0);
    const auto t = Clock::now();
    send_all(fd, "GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n");
    bool closed = false;
    const auto got = read_until_quiet(fd, milliseconds(3000), &closed);
    EXPECT_LT(ms_since(t), 1000.0);
    EXPECT_TRUE(closed);
    ::close(fd);
    return got;
  };
  const auto per_client = refused(nullptr);
  ASSERT_EQ(per_client.rfind("HTTP/1.1 503", 0), 0u) << per_client << d.log();
  EXPECT_NE(per_client.find("Retry-After: 1\r\n"), std::string::npos) << per_client;
  EXPECT_NE(per_client.find("--max-connections-per-client 4"), std::string::npos) << per_client;
  const auto body = json::parse(per_client.substr(per_client.find("\r\n\r\n") + 4), nullptr, false);
  ASSERT_TRUE(body.is_object()) << per_client;
  EXPECT_EQ(body["error"]["code"], 503);
  EXPECT_EQ(body["error"]["type"], "overloaded");
  held.push_back(hold("127.0.0.2"));  // 6 open: the total cap
  ASSERT_GE(held.back(), 0);
  const auto total = refused("127.0.0.3");
  EXPECT_EQ(total.rfind("HTTP/1.1 503", 0), 0u) << total;
  EXPECT_NE(total.find("--max-connections 6"), std::string::npos) << total;
  // The held connections are served normally, and one closing makes room.
  ASSERT_TRUE(send_all(held[0], "GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"));
  EXPECT_EQ(read_until_quiet(held[0], milliseconds(500)).rfind("HTTP/1.1 200", 0), 0u);
  ::close(held[1]);
  std::this_thread::sleep_for(milliseconds(200));
  httplib::Client c("127.0.0.1", d.port());
  auto r = c.Get("/healthz");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  for (std::size_t i = 0; i < held.size(); ++i) {
    if (i != 1) ::close(held[i]);
  }
}

// Idle keep-alive connections hold no worker (with 2 workers, 20 idle connections do
// not delay a request) and are closed after --keep-alive; pipelined requests are
// answered in order.
TEST(Connections, IdleKeepAliveConnectionsHoldNoWorkerAndAreClosed) {
  Daemon d({"--threads", "2", "--keep-alive", "1"});
  std::vector<int> idle;
  for (int i = 0; i < 20; ++i) {
    const int fd = connect_loopback(d.port());
    ASSERT_GE(fd, 0);
    ASSERT_TRUE(send_all(fd, "GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"));
    EXPECT_EQ(read_until_quiet(fd, milliseconds(300)).rfind("HTTP/1.1 200", 0), 0u);
    idle.push_back(fd);
  }
  httplib::Client c("127.0.0.1", d.port());
  c.set_read_timeout(10, 0);
  const auto t = Clock::now();
  auto r = c.Get("/healthz");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_LT(ms_since(t), 500.0);
  // Pipelining: two requests in one write, two answers in order.
  const int p = connect_loopback(d.port());
  ASSERT_TRUE(send_all(p, "GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\nGET /readyz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"));
  const auto both = read_until_quiet(p, milliseconds(500));
  const auto first = both.find("HTTP/1.1 200");
  ASSERT_NE(first, std::string::npos) << both;
  EXPECT_NE(both.find("\"status\":\"ok\""), std::string::npos) << both;
  EXPECT_NE(both.find("\"status\":\"ready\""), std::string::npos) << both;
  EXPECT_LT(both.find("\"status\":\"ok\""), both.find("\"status\":\"ready\""));
  ::close(p);
  // After the keep-alive timeout the server closes the idle ones.
  for (int fd : idle) {
    bool closed = false;
    read_until_quiet(fd, milliseconds(4000), &closed);
    EXPECT_TRUE(closed);
    ::close(fd);
  }
}

// The listening socket has SO_REUSEADDR and not SO_REUSEPORT (httplib's default): a
// second daemon on the same port fails to start instead of sharing it.
TEST(Connections, TwoDaemonsCannotBindOnePort) {
  Daemon first({});
  olivia::test::TempDir dir{"olivia-conn2"};
  ChildProcess second(oliviad(), {"--listen", "127.0.0.1:" + std::to_string(first.port()), "--data",
                                  (dir / "var").string()});
  const int status = second.wait(seconds(30));
  EXPECT_NE(status, 0);
  EXPECT_NE(status, -1000) << "the second daemon is still running: it shares the port";
  EXPECT_NE(second.output().find("cannot bind"), std::string::npos) << second.output();
}

}  // namespace
