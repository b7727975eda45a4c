// The real HTTP server on port 0, talked to over sockets.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <fstream>

#include "daemon_helpers.hpp"
#include "raw_socket.hpp"
#include "server_fixture.hpp"
#include "olivia/version.hpp"

namespace olivia::server {
namespace {

using olivia::test::ServerFixture;

nlohmann::json parse(const std::string& s) { return nlohmann::json::parse(s); }

void expect_error_json(const httplib::Result& res, int status, const std::string& type) {
  ASSERT_TRUE(res) << httplib::to_string(res.error());
  EXPECT_EQ(res->status, status) << res->body;
  auto j = parse(res->body);
  EXPECT_EQ(j["error"]["code"], status);
  EXPECT_EQ(j["error"]["type"], type);
  EXPECT_FALSE(j["error"]["message"].get<std::string>().empty());
  EXPECT_EQ(res->get_header_value("Content-Type"), "application/json");
}

using olivia::test::raw_request;

ServerConfig with_model_dir(const std::filesystem::path& dir) {
  olivia::test::write_lite_model(dir);
  ServerConfig c;
  c.model_dir = dir.string();
  return c;
}

TEST(Http, HealthzAnswersAndReadyzSaysWhyNot) {
  ServerConfig cfg;
  cfg.model_dir = "";
  ServerFixture f(cfg);
  auto c = f.client();
  auto h = c.Get("/healthz");
  ASSERT_TRUE(h);
  EXPECT_EQ(h->status, 200);
  EXPECT_FALSE(h->get_header_value("X-Request-Id").empty());
  auto r = c.Get("/readyz");
  // No --model and no active version: the bundled default model, if it exists, is loaded.
  ASSERT_TRUE(r);
  if (r->status == 503) {
    expect_error_json(r, 503, "overloaded");
    EXPECT_NE(parse(r->body)["error"]["message"].get<std::string>().find("no model"), std::string::npos);
    EXPECT_EQ(r->get_header_value("Retry-After"), "1");
  } else {
    EXPECT_EQ(r->status, 200);
  }
}

TEST(Http, ReadyOnceAModelIsLoadedAndNotWhileDraining) {
  olivia::test::TempDir models;
  ServerFixture f(with_model_dir(models / "v0001"));
  auto c = f.client();
  auto r = c.Get("/readyz");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(parse(r->body)["model_version"], "v0001");
  f.app().begin_drain();
  expect_error_json(c.Get("/readyz"), 503, "overloaded");
  EXPECT_EQ(c.Get("/healthz")->status, 200);
}

// Issue 17, item 2: one project version and the commit it was configured from.
TEST(Http, HealthzAndMetricsNameTheVersionAndCommit) {
  ServerFixture f(ServerConfig{}, /*load_model=*/false);
  auto c = f.client();
  auto h = c.Get("/healthz");
  ASSERT_TRUE(h);
  EXPECT_EQ(h->status, 200);
  const auto j = parse(h->body);
  EXPECT_EQ(j["status"], "ok");
  EXPECT_EQ(j["version"], olivia::kVersion);
  EXPECT_EQ(j["commit"], olivia::kGitCommit);
  EXPECT_EQ(std::string(olivia::kVersion).find_first_not_of("0123456789."), std::string::npos) << olivia::kVersion;
  auto m = c.Get("/metrics");
  ASSERT_TRUE(m);
  const std::string line = std::string("\nolivia_build_info{version=\"") + olivia::kVersion + "\",commit=\"" +
                           olivia::kGitCommit + "\"} 1\n";
  EXPECT_NE(m->body.find(line), std::string::npos) << m->body;
  EXPECT_NE(m->body.find("# TYPE olivia_build_info gauge"), std::string::npos);
}

TEST(Http, UnknownRoutesAndMethodsGetErrorJson) {
  ServerFixture f;
  auto c = f.client();
  expect_error_json(c.Get("/v1/nothing-here"), 404, "not_found");
  auto res = c.Post("/healthz", "", "application/json");
  expect_error_json(res, 405, "method_not_allowed");
  EXPECT_EQ(res->get_header_value("Allow"), "GET");
  expect_error_json(c.Delete("/metrics"), 405, "method_not_allowed");
}

TEST(Http, MalformedRequestLineGetsErrorJson) {
  ServerFixture f;
  auto out = raw_request(f.port(), "GARBAGE\r\n\r\n");
  EXPECT_NE(out.find("HTTP/1.1 400"), std::string::npos) << out;
  EXPECT_NE(out.find("\"invalid_request\""), std::string::npos) << out;
  // Oversize headers too.
  out = raw_request(f.port(), "GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: " + std::string(20000, 'a') + "\r\n\r\n");
  EXPECT_NE(out.find("HTTP/1.1 400"), std::string::npos) << out.substr(0, 200);
  EXPECT_NE(out.find("\"invalid_request\""), std::string::npos);
}

TEST(Http, OversizeBodiesAre413WhateverTheEncoding) {
  ServerConfig cfg;
  cfg.max_body_bytes = 4096;
  ServerFixture f(cfg);
  f.app().add_route({"POST", "/echo", Role::kNone, "echo", [](Request& r) {
                       return Response::json({{"bytes", r.body.size()}});
                     }});
  auto c = f.client();
  std::string big(10000, 'x');
  expect_error_json(c.Post("/echo", big, "application/octet-stream"), 413, "payload_too_large");
  // Chunked: no Content-Length to check, the reader must stop at the limit.
  std::string chunked = "POST /echo HTTP/1.1\r\nHost: 127.0.0.1\r\nTransfer-Encoding: chunked\r\n\r\n";
  for (int i = 0; i < 10; ++i) chunked += "3e8\r\n" + std::string(1000, 'y') + "\r\n";
  chunked += "0\r\n\r\n";
  auto out = raw_request(f.port(), chunked);
  EXPECT_NE(out.find("HTTP/1.1 413"), std::string::npos) << out.substr(0, 300);
  EXPECT_NE(out.find("payload_too_large"), std::string::npos);
  // Small chunked bodies arrive whole.
  std::string small = "POST /echo HTTP/1.1\r\nHost: 127.0.0.1\r\nTransfer-Encoding: chunked\r\nConnection: close\r\n\r\n"
                      "5\r\nhello\r\n0\r\n\r\n";
  out = raw_request(f.port(), small);
  EXPECT_NE(out.find("{\"bytes\":5}"), std::string::npos) << out;
}

TEST(Http, FormEncodedBodiesAreNotCappedAt8KB) {
  // curl -d sends application/x-www-form-urlencoded; httplib alone caps those at 8 KB.
  ServerFixture f;
  f.app().add_route({"POST", "/echo", Role::kNone, "echo", [](Request& r) {
                       return Response::json({{"bytes", r.body.size()}});
                     }});
  auto c = f.client();
  std::string body = "{\"pad\": \"" + std::string(20000, 'a') + "\"}";
  auto res = c.Post("/echo", body, "application/x-www-form-urlencoded");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(parse(res->body)["bytes"], body.size());
}

TEST(Http, ExceptionsBecome500WithoutLeakingIntoHeadersOrBody) {
  ServerFixture f;
  f.app().add_route({"GET", "/boom", Role::kNone, "boom", [](Request&) -> Response {
                       throw std::runtime_error("secret detail /etc/shadow");
                     }});
  auto res = f.client().Get("/boom");
  expect_error_json(res, 500, "internal");
  EXPECT_EQ(res->body.find("secret"), std::string::npos);
  for (const auto& [k, v] : res->headers) {
    EXPECT_EQ(v.find("secret"), std::string::npos) << k;
    EXPECT_NE(k, "EXCEPTION_WHAT");
  }
}

TEST(Http, MultipartPartsReachTheHandler) {
  ServerFixture f;
  f.app().add_route({"POST", "/parts", Role::kNone, "parts", [](Request& r) {
                       nlohmann::json j = nlohmann::json::array();
                       for (const auto& p : r.parts) j.push_back({{"name", p.name}, {"size", p.content.size()}});
                       return Response::json(j);
                     }});
  httplib::MultipartFormDataItems items = {{"image", std::string(3000, 'i'), "a.png", "image/png"},
                                           {"goal", "1,2,0", "", ""}};
  auto res = f.client().Post("/parts", items);
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  auto j = parse(res->body);
  ASSERT_EQ(j.size(), 2u);
  EXPECT_EQ(j[0]["name"], "image");
  EXPECT_EQ(j[0]["size"], 3000);
  EXPECT_EQ(j[1]["name"], "goal");
}

TEST(Http, TokensGateRoutesByRole) {
  ServerFixture f({}, true, {{Role::kOperator, "alice"}, {Role::kRobot, "jackal"}});
  const auto op = f.token("alice");
  const auto robot = f.token("jackal");
  f.app().add_route({"GET", "/op", Role::kOperator, "op", [](Request& r) {
                       return Response::json({{"actor", r.actor}});
                     }});
  auto c = f.client();
  expect_error_json(c.Get("/op"), 401, "unauthorized");
  httplib::Headers bad = {{"Authorization", "Bearer not-a-token"}};
  expect_error_json(c.Get("/op", bad), 401, "unauthorized");
  httplib::Headers as_robot = {{"Authorization", "Bearer " + robot}};
  expect_error_json(c.Get("/op", as_robot), 403, "forbidden");
  httplib::Headers as_op = {{"Authorization", "Bearer " + op}};
  auto ok = c.Get("/op", as_op);
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200);
  EXPECT_EQ(parse(ok->body)["actor"], "alice");
  // Unauthenticated service routes stay open.
  EXPECT_EQ(c.Get("/healthz")->status, 200);
}

TEST(Http, InFlightRequestsFinishWhenTheServerStops) {
  ServerFixture f;
  std::atomic<bool> entered{false};
  f.app().add_route({"GET", "/slow", Role::kNone, "slow", [&](Request&) {
                       entered = true;
                       std::this_thread::sleep_for(std::chrono::milliseconds(400));
                       return Response::json({{"done", true}});
                     }});
  int status = 0;
  std::thread t([&] {
    auto c = f.client();
    auto r = c.Get("/slow");
    status = r ? r->status : -1;
  });
  while (!entered) std::this_thread::sleep_for(std::chrono::milliseconds(2));
  f.stop();
  t.join();
  EXPECT_EQ(status, 200);
}

TEST(Http, MetricsAreInPrometheusTextFormat) {
  ServerFixture f;
  auto c = f.client();
  c.Get("/healthz");
  c.Get("/nope");
  auto m = c.Get("/metrics");
  ASSERT_TRUE(m);
  EXPECT_EQ(m->status, 200);
  EXPECT_EQ(m->get_header_value("Content-Type").rfind("text/plain; version=0.0.4", 0), 0u);
  const auto& b = m->body;
  EXPECT_NE(b.find("# TYPE olivia_http_requests_total counter"), std::string::npos);
  EXPECT_NE(b.find("olivia_http_requests_total{route=\"healthz\",method=\"GET\",status=\"200\"} 1"), std::string::npos) << b;
  EXPECT_NE(b.find("olivia_http_request_duration_seconds_bucket{route=\"healthz\",le=\"+Inf\"} 1"), std::string::npos);
  EXPECT_NE(b.find("status=\"404\""), std::string::npos);
  // Every non-comment line is "name{labels} value" or "name value".
  std::istringstream lines(b);
  std::string line;
  while (std::getline(lines, line)) {
    if (line.empty() || line[0] == '#') continue;
    auto space = line.rfind(' ');
    ASSERT_NE(space, std::string::npos) << line;
    EXPECT_NO_THROW((void)std::stod(line.substr(space + 1))) << line;
  }
}

TEST(Http, RefusesNonLoopbackWithoutTokens) {
  olivia::test::TempDir dir;
  ServerConfig cfg;
  cfg.host = "0.0.0.0";
  cfg.data_dir = (dir / "data").string();
  try {
    App app(cfg);
    FAIL() << "started on 0.0.0.0 without tokens";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("without API tokens"), std::string::npos);
  }
}

TEST(Http, OpenApiIsServedAndValidJson) {
  ServerFixture f;
  auto r = f.client().Get("/v1/openapi.json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  auto j = parse(r->body);
  EXPECT_EQ(j["openapi"].get<std::string>().rfind("3.", 0), 0u);
}

TEST(Http, EverySpecPathIsRoutedAndEveryRouteIsInTheSpec) {
  ServerFixture f;
  auto spec = parse(openapi_spec());
  std::set<std::pair<std::string, std::string>> in_spec, routed;
  for (auto& [path, ops] : spec["paths"].items()) {
    for (auto& [method, op] : ops.items()) {
      std::string m = method;
      std::transform(m.begin(), m.end(), m.begin(), ::toupper);
      in_spec.insert({m, path});
    }
  }
  for (const auto& r : f.app().router().routes()) routed.insert({r.method, r.pattern});
  EXPECT_EQ(in_spec, routed);
}

}  // namespace
}  // namespace olivia::server
