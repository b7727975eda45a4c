// olivia::client::Client against a local httplib stand-in: retries with jittered
// backoff on 429/503 honouring Retry-After, POSTs retried only with an Idempotency-Key,
// giving up, timeouts, the bearer token, typed errors; and the pure parts (the retry
// wait, SSE parser, base64, query strings).
#include <gtest/gtest.h>
#include <httplib.h>

#include <atomic>
#include <chrono>
#include <map>
#include <mutex>
#include <random>
#include <thread>

#include "olivia/client/api.hpp"
#include "olivia/version.hpp"

namespace {

using namespace olivia::client;
using Clock = std::chrono::steady_clock;

class StandIn {
 public:
  StandIn() {
    port_ = svr.bind_to_any_port("127.0.0.1");
    thread_ = std::thread([this] { svr.listen_after_bind(); });
    while (!svr.is_running()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ~StandIn() {
    svr.stop();
    thread_.join();
  }
  ClientConfig config() const {
    ClientConfig c;
    c.server = "http://127.0.0.1:" + std::to_string(port_);
    c.backoff = std::chrono::milliseconds(20);
    return c;
  }
  httplib::Server svr;

 private:
  std::thread thread_;
  int port_ = 0;
};

void api_error(httplib::Response& res, int status, const std::string& type, const std::string& msg) {
  res.status = status;
  res.set_content(nlohmann::json{{"error", {{"code", status}, {"type", type}, {"message", msg}}}}.dump(),
                  "application/json");
}

TEST(HttpClient, RetriesOn503HonouringRetryAfterThenSucceeds) {
  StandIn s;
  std::atomic<int> calls{0};
  s.svr.Get("/x", [&](const httplib::Request&, httplib::Response& res) {
    if (++calls < 3) {
      res.set_header("Retry-After", "1");
      return api_error(res, 503, "overloaded", "busy");
    }
    res.set_content("{\"ok\":true}", "application/json");
  });
  Client c(s.config());
  auto t0 = Clock::now();
  auto j = c.get_json("/x");
  auto waited = Clock::now() - t0;
  EXPECT_TRUE(j["ok"].get<bool>());
  EXPECT_EQ(calls.load(), 3);
  // Two waits of Retry-After: 1 s each, not the 20/40 ms backoff.
  EXPECT_GE(waited, std::chrono::milliseconds(1900));
  EXPECT_LT(waited, std::chrono::seconds(6));
}

TEST(HttpClient, BacksOffExponentiallyOn429WithoutRetryAfter) {
  StandIn s;
  std::vector<Clock::time_point> at;
  std::mutex mu;
  s.svr.Get("/x", [&](const httplib::Request&, httplib::Response& res) {
    std::lock_guard<std::mutex> l(mu);
    at.push_back(Clock::now());
    if (at.size() < 4) return api_error(res, 429, "overloaded", "slow down");
    res.set_content("{}", "application/json");
  });
  auto cfg = s.config();
  cfg.backoff = std::chrono::milliseconds(100);
  Client c(cfg);
  EXPECT_NO_THROW(c.get_json("/x"));
  ASSERT_EQ(at.size(), 4u);
  auto gap = [&](int i) { return std::chrono::duration_cast<std::chrono::milliseconds>(at[i + 1] - at[i]).count(); };
  // Equal jitter: retry n waits within [d/2, d], d = 100 ms * 2^n.
  EXPECT_GE(gap(0), 45);   // [50, 100] ms
  EXPECT_GE(gap(1), 95);   // [100, 200] ms
  EXPECT_GE(gap(2), 195);  // [200, 400] ms
  EXPECT_LT(gap(2), 1500);
  EXPECT_GT(gap(2), gap(0));
}

TEST(RetryWait, EqualJitterStaysWithinHalfTheBackoffAndTheCap) {
  ClientConfig cfg;
  cfg.backoff = std::chrono::milliseconds(100);
  cfg.max_backoff = std::chrono::milliseconds(1000);
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int attempt = 0; attempt < 40; ++attempt) {
    const auto d = std::min<std::int64_t>(1000, 100LL << std::min(attempt, 20));
    std::int64_t lo = INT64_MAX, hi = 0;
    for (int i = 0; i < 200; ++i) {
      const auto w = retry_wait(cfg, attempt, std::nullopt, u(rng)).count();
      ASSERT_GE(w, 0);
      ASSERT_LE(w, 1000) << attempt;  // never past the cap, whatever the attempt
      ASSERT_GE(w, d / 2) << attempt;
      ASSERT_LE(w, d) << attempt;
      lo = std::min(lo, w);
      hi = std::max(hi, w);
    }
    EXPECT_GT(hi - lo, d / 4) << "no jitter at attempt " << attempt;  // the draws spread
  }
  EXPECT_EQ(retry_wait(cfg, 0, std::nullopt, 0.0).count(), 50);
  EXPECT_EQ(retry_wait(cfg, 2, std::nullopt, 0.0).count(), 200);
  // Retry-After is a floor, and the cap still holds.
  EXPECT_EQ(retry_wait(cfg, 0, std::chrono::milliseconds(700), 0.5).count(), 700);
  EXPECT_EQ(retry_wait(cfg, 3, std::chrono::milliseconds(100), 0.0).count(), 400);
  EXPECT_EQ(retry_wait(cfg, 0, std::chrono::milliseconds(5000), 0.9).count(), 1000);
  // Degenerate settings never go negative.
  cfg.backoff = std::chrono::milliseconds(0);
  EXPECT_EQ(retry_wait(cfg, 5, std::nullopt, 0.99).count(), 0);
}

TEST(HttpClient, APostWithoutAnIdempotencyKeyIsSentOnce) {
  StandIn s;
  std::atomic<int> calls{0};
  std::atomic<bool> had_key{false};
  s.svr.Post("/x", [&](const httplib::Request& req, httplib::Response& res) {
    ++calls;
    if (req.has_header("Idempotency-Key")) had_key = true;
    api_error(res, 503, "overloaded", "busy");
  });
  auto cfg = s.config();
  cfg.idempotency_keys = false;
  Client c(cfg);
  EXPECT_EQ(c.post("/x", "{}", "application/json").status, 503);
  EXPECT_EQ(calls.load(), 1);
  EXPECT_EQ(c.post_multipart("/x", {{"f", "bytes", "f.bin", "application/octet-stream"}}).status, 503);
  EXPECT_EQ(calls.load(), 2);
  // An explicit "" is no key either, whatever the setting.
  Client keyed(s.config());
  EXPECT_EQ(keyed.post("/x", "{}", "application/json", "").status, 503);
  EXPECT_EQ(calls.load(), 3);
  EXPECT_FALSE(had_key.load());
}

TEST(HttpClient, APostWithAnIdempotencyKeyIsRetriedWithTheSameKey) {
  StandIn s;
  std::mutex mu;
  std::vector<std::string> keys;
  std::map<std::string, int> tries;
  s.svr.Post("/x", [&](const httplib::Request& req, httplib::Response& res) {
    std::lock_guard lock(mu);
    const auto k = req.get_header_value("Idempotency-Key");
    keys.push_back(k);
    const int n = ++tries[k];
    if (n < 3) return api_error(res, n == 1 ? 503 : 429, "overloaded", "busy");  // two refusals per key
    res.status = 201;
    res.set_content("{\"id\": 1}", "application/json");
  });
  Client c(s.config());
  EXPECT_EQ(c.post_json("/x", {{"kind", "rebuild_bank"}})["id"], 1);
  EXPECT_EQ(c.post_multipart("/x", {{"f", "bytes", "f.bin", "application/octet-stream"}}).status, 201);
  EXPECT_EQ(c.post("/x", "{}", "application/json", "my-key-1").status, 201);  // the caller's own key
  std::lock_guard lock(mu);
  ASSERT_EQ(keys.size(), 9u);
  EXPECT_EQ(keys[0].size(), 32u);  // 128 random bits, hex
  EXPECT_EQ(keys[0].find_first_not_of("0123456789abcdef"), std::string::npos) << keys[0];
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(keys[static_cast<std::size_t>(3 * i + 1)], keys[static_cast<std::size_t>(3 * i)]);
    EXPECT_EQ(keys[static_cast<std::size_t>(3 * i + 2)], keys[static_cast<std::size_t>(3 * i)]);
  }
  EXPECT_NE(keys[3], keys[0]);  // a new POST, a new key
  EXPECT_EQ(keys[3].size(), 32u);
  EXPECT_EQ(keys[6], "my-key-1");
  EXPECT_NE(new_idempotency_key(), new_idempotency_key());
}

TEST(HttpClient, AKeyedPostWaitsOutItsKeyInProgress) {
  StandIn s;
  std::atomic<int> calls{0};
  s.svr.Post("/x", [&](const httplib::Request&, httplib::Response& res) {
    if (++calls == 1) return api_error(res, 409, "idempotency_key_in_progress", "the first try still runs");
    res.status = 201;
    res.set_content("{}", "application/json");
  });
  s.svr.Get("/x", [&](const httplib::Request&, httplib::Response& res) {
    ++calls;
    api_error(res, 409, "conflict", "a plain conflict");
  });
  Client c(s.config());
  EXPECT_EQ(c.post("/x", "{}", "application/json").status, 201);
  EXPECT_EQ(calls.load(), 2);
  EXPECT_EQ(c.get("/x").status, 409);  // any other 409 is an answer
  EXPECT_EQ(calls.load(), 3);
}

TEST(HttpClient, AKeyedPostIsRetriedAfterAConnectionFailureAndAnUnkeyedOneIsNot) {
  // The first try gets no answer in time (as from a daemon that died mid-request); the
  // retry, with the same key, gets one. A POST without a key is not sent again.
  StandIn s;
  std::mutex mu;
  std::vector<std::string> keys;
  s.svr.Post("/x", [&](const httplib::Request& req, httplib::Response& res) {
    const auto k = req.get_header_value("Idempotency-Key");
    std::size_t n;
    {
      std::lock_guard lock(mu);
      keys.push_back(k);
      n = keys.size();
    }
    if (n == 1 || k.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(500));  // past the read timeout
    res.set_content("{}", "application/json");
  });
  auto cfg = s.config();
  cfg.read_timeout = std::chrono::milliseconds(200);
  Client c(cfg);
  EXPECT_EQ(c.post("/x", "{}", "application/json").status, 200);
  cfg.idempotency_keys = false;
  Client once(cfg);
  EXPECT_THROW(once.post("/x", "{}", "application/json"), UnreachableError);
  std::this_thread::sleep_for(std::chrono::milliseconds(400));  // any retry would have come by now
  std::lock_guard lock(mu);
  ASSERT_EQ(keys.size(), 3u);
  EXPECT_FALSE(keys[0].empty());
  EXPECT_EQ(keys[1], keys[0]);
  EXPECT_TRUE(keys[2].empty());
}

TEST(HttpClient, GivesUpAfterMaxRetriesWithATypedOverloadedError) {
  StandIn s;
  std::atomic<int> calls{0};
  s.svr.Get("/x", [&](const httplib::Request&, httplib::Response& res) {
    ++calls;
    api_error(res, 429, "overloaded", "plan queue full");
  });
  auto cfg = s.config();
  cfg.max_retries = 2;
  Client c(cfg);
  try {
    c.get_json("/x");
    FAIL() << "expected OverloadedError";
  } catch (const OverloadedError& e) {
    EXPECT_EQ(e.status(), 429);
    EXPECT_EQ(e.type(), "overloaded");
    EXPECT_STREQ(e.what(), "plan queue full");
    EXPECT_EQ(e.kind(), olivia::ErrorKind::kOverloaded);
  }
  EXPECT_EQ(calls.load(), 3);  // the first try and two retries
}

TEST(HttpClient, RetryAfterIsCappedByMaxBackoff) {
  StandIn s;
  std::atomic<int> calls{0};
  s.svr.Get("/x", [&](const httplib::Request&, httplib::Response& res) {
    if (++calls == 1) {
      res.set_header("Retry-After", "120");
      return api_error(res, 503, "overloaded", "draining");
    }
    res.set_content("{}", "application/json");
  });
  auto cfg = s.config();
  cfg.max_backoff = std::chrono::milliseconds(300);
  Client c(cfg);
  auto t0 = Clock::now();
  c.get_json("/x");
  EXPECT_LT(Clock::now() - t0, std::chrono::seconds(3));
  EXPECT_EQ(calls.load(), 2);
}

TEST(HttpClient, ReadTimeoutIsAnUnreachableError) {
  StandIn s;
  s.svr.Get("/slow", [&](const httplib::Request&, httplib::Response& res) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1500));
    res.set_content("{}", "application/json");
  });
  auto cfg = s.config();
  cfg.read_timeout = std::chrono::milliseconds(200);
  cfg.max_retries = 0;
  Client c(cfg);
  auto t0 = Clock::now();
  EXPECT_THROW(c.get_json("/slow"), UnreachableError);
  EXPECT_LT(Clock::now() - t0, std::chrono::milliseconds(1400));
}

TEST(HttpClient, NothingListeningIsUnreachableWithStatusZero) {
  int port;
  {
    StandIn s;  // take a free port, then close it
    port = std::stoi(s.config().server.substr(s.config().server.rfind(':') + 1));
  }
  ClientConfig cfg;
  cfg.server = "http://127.0.0.1:" + std::to_string(port);
  cfg.max_retries = 1;
  cfg.backoff = std::chrono::milliseconds(10);
  Client c(cfg);
  try {
    c.get("/healthz");
    FAIL();
  } catch (const UnreachableError& e) {
    EXPECT_EQ(e.status(), 0);
    EXPECT_EQ(e.kind(), olivia::ErrorKind::kUnavailable);
  }
}

TEST(HttpClient, SendsTheBearerToken) {
  StandIn s;
  std::string auth;
  s.svr.Get("/x", [&](const httplib::Request& req, httplib::Response& res) {
    auth = req.get_header_value("Authorization");
    res.set_content("{}", "application/json");
  });
  auto cfg = s.config();
  cfg.token = "olv_0123456789abcdef";
  Client c(cfg);
  c.get_json("/x");
  EXPECT_EQ(auth, "Bearer olv_0123456789abcdef");
}

// Issue 17, item 2: every request says which client and version sent it.
TEST(HttpClient, SendsItsVersionInTheUserAgent) {
  StandIn s;
  std::mutex mu;
  std::vector<std::string> agents;
  auto record = [&](const httplib::Request& req, httplib::Response& res) {
    std::lock_guard lock(mu);
    agents.push_back(req.get_header_value("User-Agent"));
    res.set_content("{}", "application/json");
  };
  s.svr.Get("/x", record);
  s.svr.Post("/x", record);
  s.svr.Patch("/x", record);
  s.svr.Delete("/x", record);
  s.svr.Get("/events", [&](const httplib::Request& req, httplib::Response& res) {
    {
      std::lock_guard lock(mu);
      agents.push_back(req.get_header_value("User-Agent"));
    }
    res.set_content("data: {}\n\n", "text/event-stream");
  });
  auto cfg = s.config();
  cfg.token = "olv_0123456789abcdef";
  Client c(cfg);
  c.get_json("/x");
  c.post_json("/x", {{"a", 1}});
  c.patch_json("/x", {{"a", 1}});
  c.del("/x");
  c.post_multipart("/x", {{"f", "bytes", "f.bin", "application/octet-stream"}});
  std::string err;
  EXPECT_EQ(c.get_stream("/events", [](std::string_view) { return true; }, &err), 200);
  std::lock_guard lock(mu);
  ASSERT_EQ(agents.size(), 6u);
  for (const auto& a : agents) EXPECT_EQ(a, std::string("olivia/") + olivia::kVersion);
}

TEST(HttpClient, ErrorBodiesBecomeTypedErrors) {
  StandIn s;
  s.svr.Get(R"(/status/(\d+))", [&](const httplib::Request& req, httplib::Response& res) {
    int st = std::stoi(req.matches[1]);
    // Appended, not "t" + to_string(): GCC 12 warns (-Wrestrict, a false positive) on
    // the inlined prepend.
    std::string type = "t", message = "m";
    type += std::to_string(st);
    message += std::to_string(st);
    api_error(res, st, type, message);
  });
  auto cfg = s.config();
  cfg.max_retries = 0;
  Client c(cfg);
  auto expect = [&](int status, auto tag) {
    using E = decltype(tag);
    try {
      c.get_json("/status/" + std::to_string(status));
      ADD_FAILURE() << status << " did not throw";
    } catch (const E& e) {
      EXPECT_EQ(e.status(), status);
      EXPECT_EQ(e.type(), "t" + std::to_string(status));
      EXPECT_STREQ(e.what(), ("m" + std::to_string(status)).c_str());
    } catch (const std::exception& e) {
      ADD_FAILURE() << status << " threw the wrong type: " << e.what();
    }
  };
  expect(400, InvalidRequestError(0, "", ""));
  expect(401, UnauthorizedError(0, "", ""));
  expect(403, ForbiddenError(0, "", ""));
  expect(404, NotFoundError(0, "", ""));
  expect(409, ConflictError(0, "", ""));
  expect(413, PayloadTooLargeError(0, "", ""));
  expect(415, UnsupportedMediaTypeError(0, "", ""));
  expect(503, OverloadedError(0, "", ""));
  expect(500, ServerError(0, "", ""));
}

TEST(HttpClient, NonJsonErrorKeepsTheStatusAndBody) {
  StandIn s;
  s.svr.Get("/x", [](const httplib::Request&, httplib::Response& res) {
    res.status = 502;
    res.set_content("bad gateway", "text/plain");
  });
  auto cfg = s.config();
  cfg.max_retries = 0;
  Client c(cfg);
  try {
    c.get_json("/x");
    FAIL();
  } catch (const ServerError& e) {
    EXPECT_EQ(e.status(), 502);
    EXPECT_EQ(e.type(), "http_502");
    EXPECT_STREQ(e.what(), "bad gateway");
  }
}

TEST(HttpClient, InvalidJsonOn200IsABadResponse) {
  StandIn s;
  s.svr.Get("/x", [](const httplib::Request&, httplib::Response& res) { res.set_content("{nope", "application/json"); });
  Client c(s.config());
  EXPECT_THROW(c.get_json("/x"), BadResponseError);
}

TEST(SseParser, SplitsEventsAcrossChunksAndSkipsComments) {
  std::vector<SseParser::Event> got;
  SseParser p([&](const SseParser::Event& e) {
    got.push_back(e);
    return true;
  });
  std::string stream = ": ping\n\nevent: progress\nid: 4\ndata: {\"a\":\ndata: 1}\n\ndata: plain\r\n\r\n";
  for (char ch : stream) p.feed(std::string_view(&ch, 1));  // worst case: one byte a chunk
  p.finish();
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[0].event, "progress");
  EXPECT_EQ(got[0].id, "4");
  EXPECT_EQ(got[0].data, "{\"a\":\n1}");
  EXPECT_EQ(got[1].event, "message");
  EXPECT_EQ(got[1].data, "plain");
}

TEST(SseParser, StopsWhenTheCallbackSaysSo) {
  int n = 0;
  SseParser p([&](const SseParser::Event&) { return ++n < 2; });
  EXPECT_FALSE(p.feed("data: 1\n\ndata: 2\n\ndata: 3\n\n"));
  EXPECT_EQ(n, 2);
}

TEST(SseParser, JobEventsCarryTheParsedJob) {
  SseParser::Event e;
  e.event = "progress";
  e.data = R"({"id": 3, "kind": "llu_update", "state": "running", "progress": {"fraction": 0.5, "step": 10, "loss": 0.25}})";
  auto je = to_job_event(e);
  ASSERT_TRUE(je.job.has_value());
  EXPECT_EQ(je.job->id, 3);
  EXPECT_DOUBLE_EQ(je.job->progress, 0.5);
  EXPECT_EQ(je.job->step, 10);
  EXPECT_DOUBLE_EQ(je.job->loss.value(), 0.25);
  e.data = "not json";
  EXPECT_FALSE(to_job_event(e).job.has_value());
}

TEST(Encoding, Base64RoundTripsEveryLength) {
  std::string bytes;
  for (int n = 0; n < 40; ++n) {
    EXPECT_EQ(base64_decode(base64_encode(bytes)), bytes) << n;
    bytes.push_back(static_cast<char>(n * 37 + 200));
  }
  EXPECT_EQ(base64_encode("Man"), "TWFu");
  EXPECT_EQ(base64_encode("Ma"), "TWE=");
  EXPECT_EQ(base64_encode("M"), "TQ==");
  EXPECT_THROW(base64_decode("TW!u"), InvalidRequestError);
}

TEST(Encoding, ListQueryIsUrlEncoded) {
  ListOptions o;
  EXPECT_EQ(o.query(), "");
  o.limit = 10;
  o.cursor = "42";
  o.filters["source"] = "operator:al ice";
  EXPECT_EQ(o.query(), "?limit=10&cursor=42&source=operator%3Aal%20ice");
}

}  // namespace
