// Loopback safety (issue 17, item 1), against the real oliviad binary: a page on another
// site must not drive a loopback daemon that runs without tokens, and a page on a
// rebound name must not read it. Each attack is sent as the browser sent it when it was
// measured (a "simple" text/plain POST with the page's Origin, which needs no CORS
// preflight), and what it must change is checked afterwards (no token, no job).
#include <gtest/gtest.h>
#include <httplib.h>
#include <signal.h>

#include <atomic>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "olivia/server/auth.hpp"
#include "olivia/server/config.hpp"
#include "olivia/server/origin_guard.hpp"
#include "process.hpp"
#include "test_support.hpp"

namespace {

using nlohmann::json;
using olivia::test::ChildProcess;
using std::chrono::milliseconds;
using std::chrono::seconds;

std::string oliviad() { return (olivia::test::binary_dir() / "server" / "oliviad").string(); }

// One oliviad on 127.0.0.1 with the bundled default model; a thread drains its stderr
// (one log line per request).
class Daemon {
 public:
  explicit Daemon(const std::vector<std::string>& extra = {}) {
    std::vector<std::string> args = {"--listen", "127.0.0.1:0", "--data", (dir_ / "var").string()};
    args.insert(args.end(), extra.begin(), extra.end());
    proc_ = std::make_unique<ChildProcess>(oliviad(), args);
    const auto line = proc_->wait_for_line("\"listening\"", seconds(60));
    if (line.empty()) throw std::runtime_error("oliviad did not start: " + proc_->output());
    port_ = json::parse(line)["port"].get<int>();
    drain_ = std::thread([this] {
      while (!stop_drain_) proc_->wait_for_line("\n", milliseconds(50));
    });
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
  std::string self() const { return "127.0.0.1:" + std::to_string(port_); }
  const olivia::test::TempDir& dir() const { return dir_; }
  httplib::Client client() const {
    httplib::Client c("127.0.0.1", port_);
    c.set_read_timeout(10, 0);
    return c;
  }

 private:
  olivia::test::TempDir dir_{"olivia-loopback"};
  std::unique_ptr<ChildProcess> proc_;
  int port_ = 0;
  std::thread drain_;
  std::atomic<bool> stop_drain_{false};
};

// One overload each, so that a braced header list is unambiguous.
httplib::Result get(httplib::Client& c, const std::string& path, const httplib::Headers& h = {}) {
  return c.Get(path.c_str(), h);
}
httplib::Result post(httplib::Client& c, const std::string& path, const httplib::Headers& h, const std::string& body,
                     const std::string& content_type) {
  return c.Post(path.c_str(), h, body, content_type.c_str());
}

// The error JSON's type and message of an answer (empty when it is not one).
std::pair<std::string, std::string> error_of(const httplib::Result& r) {
  const auto j = json::parse(r->body, nullptr, false);
  if (!j.is_object() || !j.contains("error")) return {};
  return {j["error"].value("type", ""), j["error"].value("message", "")};
}

json tokens_of(const Daemon& d) {
  auto r = d.client().Get("/v1/tokens");
  EXPECT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  return json::parse(r->body)["tokens"];
}

// Exactly the measured attack: a page on http://evil.example posts a token request as
// text/plain (no preflight) to the operator's loopback daemon. It used to create an
// admin token and lock the operator out.
TEST(Loopback, ACrossSiteTextPlainTokenRequestIsRefusedAndCreatesNoToken) {
  Daemon d;
  auto c = d.client();
  const std::string body = R"({"role": "admin", "name": "evil"})";
  const httplib::Headers page = {{"Origin", "http://evil.example"}};
  auto r = post(c, "/v1/tokens", page, body, "text/plain");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 403) << r->body;
  const auto [type, message] = error_of(r);
  EXPECT_EQ(type, "forbidden");
  EXPECT_NE(message.find("cross-site request refused"), std::string::npos) << message;
  EXPECT_NE(message.find("http://evil.example"), std::string::npos) << message;
  // Newer browsers also say where the request comes from; older ones send no Origin on
  // some requests: the body type alone is refused too (415), whatever the Origin.
  const httplib::Headers modern = {{"Origin", "http://evil.example"}, {"Sec-Fetch-Site", "cross-site"},
                                   {"Sec-Fetch-Mode", "no-cors"}, {"Sec-Fetch-Dest", "empty"}};
  EXPECT_EQ(post(c, "/v1/tokens", modern, body, "text/plain")->status, 403);
  auto bare = post(c, "/v1/tokens", {}, body, "text/plain");
  EXPECT_EQ(bare->status, 415) << bare->body;
  EXPECT_EQ(post(c, "/v1/tokens", {}, body, "application/x-www-form-urlencoded")->status, 415);
  // The same page starting a job or activating a version.
  EXPECT_EQ(post(c, "/v1/jobs", page, R"({"kind": "rebuild_bank"})", "text/plain")->status, 403);
  EXPECT_EQ(post(c, "/v1/models/default/activate", page, "", "text/plain")->status, 403);
  // Nothing was created, and the operator's own requests still work.
  EXPECT_TRUE(tokens_of(d).empty()) << tokens_of(d).dump();
  auto jobs = c.Get("/v1/jobs");
  ASSERT_TRUE(jobs);
  EXPECT_EQ(jobs->status, 200);
  EXPECT_TRUE(json::parse(jobs->body)["jobs"].empty()) << jobs->body;
}

// DNS rebinding: evil.example re-pointed at 127.0.0.1, so the browser treats the
// daemon's answers as evil.example's own; only the Host header tells.
TEST(Loopback, ARebindingHostIsRefused) {
  Daemon d;
  auto c = d.client();
  const std::string port = std::to_string(d.port());
  const std::vector<std::string> rebound = {"evil.example:" + port,           "evil.example",
                                            "127.0.0.1.evil.example:" + port, "localhost.evil.example:" + port,
                                            "[::2]:" + port,                  "127.0.0.1:" + port + "@evil"};
  for (const auto& host : rebound) {
    for (const char* path : {"/v1/tokens", "/healthz", "/metrics", "/"}) {
      auto r = get(c, path, {{"Host", host}});
      ASSERT_TRUE(r) << host << " " << path;
      EXPECT_EQ(r->status, 421) << host << " " << path << ": " << r->body;
      EXPECT_EQ(error_of(r).first, "misdirected_request") << r->body;
    }
  }
  auto r = post(c, "/v1/tokens", {{"Host", "evil.example:" + port}}, R"({"role": "admin", "name": "evil"})",
                  "application/json");
  EXPECT_EQ(r->status, 421);
  EXPECT_NE(error_of(r).second.find("DNS rebinding"), std::string::npos) << r->body;
  EXPECT_TRUE(tokens_of(d).empty());
}

// The daemon's own origin (the console it serves, under any of its names) and clients
// that are not browsers (curl, robots, the olivia CLI) are answered.
TEST(Loopback, SameOriginRequestsAndNonBrowserClientsAreAllowed) {
  Daemon d;
  auto c = d.client();
  const std::string port = std::to_string(d.port());
  // The console's fetch(): same-origin, JSON.
  for (const std::string name : {"127.0.0.1", "localhost", "[::1]"}) {
    const std::string host = name + ":" + port;
    const httplib::Headers console = {{"Host", host}, {"Origin", "http://" + host}, {"Sec-Fetch-Site", "same-origin"},
                                      {"Sec-Fetch-Mode", "cors"}, {"Sec-Fetch-Dest", "empty"}};
    auto r = get(c, "/v1/tokens", console);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << host << ": " << r->body;
    EXPECT_EQ(get(c, "/healthz", console)->status, 200) << host;
  }
  const std::string host = d.self();
  const httplib::Headers console = {{"Origin", "http://" + host}, {"Sec-Fetch-Site", "same-origin"}};
  auto created = post(c, "/v1/tokens", console, R"({"role": "robot", "name": "jackal-3"})", "application/json");
  ASSERT_TRUE(created);
  EXPECT_EQ(created->status, 201) << created->body;
  // A typed address or a bookmark (Sec-Fetch-Site: none) and a link from another site
  // (a top-level navigation) open the console; no fetch from that site is answered.
  const httplib::Headers typed = {{"Sec-Fetch-Site", "none"}, {"Sec-Fetch-Mode", "navigate"},
                                  {"Sec-Fetch-Dest", "document"}};
  EXPECT_EQ(get(c, "/", typed)->status, 200);
  const httplib::Headers linked = {{"Sec-Fetch-Site", "cross-site"}, {"Sec-Fetch-Mode", "navigate"},
                                   {"Sec-Fetch-Dest", "document"}};
  EXPECT_EQ(get(c, "/", linked)->status, 200);
  const httplib::Headers framed = {{"Sec-Fetch-Site", "cross-site"}, {"Sec-Fetch-Mode", "navigate"},
                                   {"Sec-Fetch-Dest", "iframe"}};
  EXPECT_EQ(get(c, "/", framed)->status, 403);
  // curl and the client library: a Host of 127.0.0.1[:port] or localhost, no Origin.
  EXPECT_EQ(c.Get("/v1/tokens")->status, 200);
  EXPECT_EQ(get(c, "/healthz", {{"Host", "localhost"}})->status, 200);
  EXPECT_EQ(get(c, "/healthz", {{"Host", "127.0.0.1:9000"}})->status, 200);  // ssh -L 9000:127.0.0.1:PORT
  EXPECT_EQ(tokens_of(d).size(), 1u);
}

// Sec-Fetch-Site alone (a fetch with mode "no-cors" and no Origin, or a GET) is enough.
TEST(Loopback, SecFetchSiteCrossSiteOrSameSiteIsRefused) {
  Daemon d;
  auto c = d.client();
  for (const char* site : {"cross-site", "same-site", "CROSS-SITE"}) {
    const httplib::Headers h = {{"Sec-Fetch-Site", site}, {"Sec-Fetch-Mode", "no-cors"}};
    auto r = post(c, "/v1/tokens", h, R"({"role": "admin", "name": "evil"})", "application/json");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 403) << site << ": " << r->body;
    EXPECT_NE(error_of(r).second.find("Sec-Fetch-Site"), std::string::npos) << r->body;
    EXPECT_EQ(get(c, "/v1/tokens", h)->status, 403) << site;
    EXPECT_EQ(get(c, "/v1/images/1/content", h)->status, 403) << site;
  }
  // An Origin on another port of the same host (a dev server, say) is another origin.
  const httplib::Headers other_port = {{"Origin", "http://127.0.0.1:3000"}};
  EXPECT_EQ(post(c, "/v1/tokens", other_port, R"({"role": "admin", "name": "evil"})", "application/json")->status, 403);
  EXPECT_EQ(
      post(c, "/v1/tokens", {{"Origin", "null"}}, R"({"role": "admin", "name": "evil"})", "application/json")->status,
      403);
  // Without a port the Origin means the scheme's default one (80), another origin. (The
  // scheme itself is not compared: behind a TLS proxy the daemon's own page is https.)
  EXPECT_EQ(post(c, "/v1/tokens", {{"Origin", "http://127.0.0.1"}}, R"({"role": "admin", "name": "evil"})",
                 "application/json")
                ->status,
            403);
  EXPECT_TRUE(tokens_of(d).empty());
}

// A name the operator configured (the robot's hostname, say) is accepted as Host and as
// the console's origin; a pinned port must match.
TEST(Loopback, AConfiguredAllowedHostIsAccepted) {
  Daemon d({"--allowed-host", "olivia.lab", "--allowed-host", "pinned.lab:1"});
  auto c = d.client();
  const std::string host = "olivia.lab:" + std::to_string(d.port());
  const httplib::Headers console = {{"Host", host}, {"Origin", "http://" + host}, {"Sec-Fetch-Site", "same-origin"}};
  EXPECT_EQ(get(c, "/healthz", {{"Host", host}})->status, 200);
  EXPECT_EQ(get(c, "/healthz", {{"Host", "OLIVIA.LAB"}})->status, 200);
  auto created = post(c, "/v1/tokens", console, R"({"role": "robot", "name": "r1"})", "application/json");
  ASSERT_TRUE(created);
  EXPECT_EQ(created->status, 201) << created->body;
  EXPECT_EQ(get(c, "/healthz", {{"Host", "pinned.lab:1"}})->status, 200);
  EXPECT_EQ(get(c, "/healthz", {{"Host", "pinned.lab:" + std::to_string(d.port())}})->status, 421);
  EXPECT_EQ(get(c, "/healthz", {{"Host", "sub.olivia.lab"}})->status, 421);
  // An allowed name does not make another site's page same-origin.
  const httplib::Headers foreign_page = {{"Host", host}, {"Origin", "http://evil.example"}};
  EXPECT_EQ(post(c, "/v1/tokens", foreign_page, R"({"role": "admin", "name": "e"})", "application/json")->status, 403);
}

// With tokens a page cannot send the bearer token, so only Host is checked, and only
// under --check-host on (a proxy in front may pass its own Host).
TEST(Loopback, WithTokensTheHostCheckIsBehindCheckHost) {
  olivia::test::TempDir tokens_dir("olivia-loopback-tokens");
  const std::string token = olivia::server::generate_token();
  olivia::test::write_file(tokens_dir / "tokens", "admin ops " + token + "\n");
  const std::string file = (tokens_dir / "tokens").string();
  const httplib::Headers rebound = {{"Host", "evil.example"}, {"Authorization", "Bearer " + token}};
  {
    Daemon d({"--tokens", file});
    auto c = d.client();
    EXPECT_EQ(get(c, "/healthz", rebound)->status, 200);
    EXPECT_EQ(get(c, "/v1/tokens", rebound)->status, 200);
    // A cross-site page without the token gets 401, with it (a script the operator runs
    // from another origin, which then holds the token anyway) the usual answer.
    EXPECT_EQ(post(c, "/v1/tokens", {{"Origin", "http://evil.example"}}, R"({"role": "admin", "name": "e"})",
                     "text/plain")
                  ->status,
              401);
  }
  {
    Daemon d({"--tokens", file, "--check-host", "on"});
    auto c = d.client();
    EXPECT_EQ(get(c, "/healthz", rebound)->status, 421);
    EXPECT_EQ(get(c, "/v1/tokens", rebound)->status, 421);
    EXPECT_EQ(get(c, "/v1/tokens", {{"Authorization", "Bearer " + token}})->status, 200);
  }
}

// JSON routes take application/json only; parameters and case are fine.
TEST(Loopback, JsonBodiesMustBeApplicationJson) {
  Daemon d;
  auto c = d.client();
  const std::string body = R"({"role": "robot", "name": "r1"})";
  for (const char* ct : {"text/plain", "application/x-www-form-urlencoded", "text/plain; charset=utf-8", ""}) {
    auto r = post(c, "/v1/tokens", {}, body, ct);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 415) << "'" << ct << "': " << r->body;
    EXPECT_NE(error_of(r).second.find("application/json"), std::string::npos) << r->body;
  }
  EXPECT_TRUE(tokens_of(d).empty());
  EXPECT_EQ(post(c, "/v1/tokens", {}, body, "Application/JSON; charset=utf-8")->status, 201);
}

// The k8s Secret ships placeholders; the daemon must refuse them, not serve a publicly
// known admin token. The Secret's own lines are used, as `kubectl apply -k` would mount.
TEST(Loopback, ThePlaceholderTokensOfTheK8sSecretAreRefused) {
  std::istringstream yaml(olivia::test::read_file(olivia::test::source_dir() / "docker" / "k8s" / "secret.yaml"));
  std::string line, tokens;
  bool in_block = false;
  std::vector<std::string> shipped;
  while (std::getline(yaml, line)) {
    if (line.find("tokens: |") != std::string::npos) {
      in_block = true;
      continue;
    }
    if (!in_block) continue;
    if (line.empty() || line[0] != ' ') break;
    const auto text = line.substr(line.find_first_not_of(' '));
    tokens += text + "\n";
    if (text[0] != '#') shipped.push_back(text.substr(text.rfind(' ') + 1));
  }
  ASSERT_FALSE(shipped.empty()) << "no token lines in docker/k8s/secret.yaml";
  olivia::test::TempDir dir("olivia-loopback-secret");
  olivia::test::write_file(dir / "tokens", tokens);
  for (const auto& listen : {"127.0.0.1:0", "0.0.0.0:0"}) {
    ChildProcess p(oliviad(),
                   {"--listen", listen, "--data", (dir / "var").string(), "--tokens", (dir / "tokens").string()});
    EXPECT_EQ(p.wait(seconds(30)), 1) << p.output();
    EXPECT_NE(p.output().find("is a placeholder"), std::string::npos) << p.output();
    EXPECT_NE(p.output().find("openssl rand"), std::string::npos) << p.output();
    EXPECT_EQ(p.output().find("\"listening\""), std::string::npos) << p.output();
    for (const auto& t : shipped) EXPECT_EQ(p.output().find(t), std::string::npos) << "the token is in the output";
  }
  // The rule itself: the usual placeholder words and runs, any case; real tokens pass.
  for (const std::string bad : {"olv_CHANGE_ME_0123456789abcdef", "please-replace-this-token", "example-token-0123456789",
                                "olv_placeholder_0123456789", "olv_0123aaaaaaaa4567890123"}) {
    olivia::test::write_file(dir / "one", "robot r1 " + bad + "\n");
    EXPECT_THROW(olivia::server::TokenAuth(nullptr, (dir / "one").string()), olivia::Error) << bad;
  }
  for (const std::string& good : std::vector<std::string>{olivia::server::generate_token(),
                                                          "5b0e9f3c1d7a44e2b8c6a0f19d3e7b52",
                                                          "k3Vq9ZrT1bXo7LmP2sYw8NcA4uHe6DjF0gRi5tQx/Ek="}) {
    olivia::test::write_file(dir / "one", "robot r1 " + good + "\n");
    EXPECT_NO_THROW(olivia::server::TokenAuth(nullptr, (dir / "one").string())) << good;
  }
}

// The pure parts: Host and authority parsing, the allowed names.
TEST(Loopback, HostParsingAndTheAllowedNames) {
  using olivia::server::host_allowed;
  using olivia::server::parse_host_port;
  EXPECT_EQ(parse_host_port("LocalHost:8080")->host, "localhost");
  EXPECT_EQ(parse_host_port("LocalHost:8080")->port, 8080);
  EXPECT_EQ(parse_host_port("[::1]:81")->host, "::1");
  EXPECT_EQ(parse_host_port("[::1]")->port, -1);
  EXPECT_EQ(parse_host_port("localhost.")->host, "localhost");
  for (const char* bad : {"", "::1", "a b", "x:y", "x:123456", "[::1", "[::1]x", "a/b", "a@b", "[zz]"}) {
    EXPECT_FALSE(parse_host_port(bad)) << bad;
  }
  olivia::server::ServerConfig c;
  EXPECT_TRUE(host_allowed("127.0.0.1:8080", c, ""));
  EXPECT_TRUE(host_allowed("[::1]:8080", c, ""));
  EXPECT_FALSE(host_allowed("127.0.0.2:8080", c, ""));
  EXPECT_TRUE(host_allowed("10.0.0.5:8080", c, "10.0.0.5"));        // the address it arrived on
  EXPECT_TRUE(host_allowed("10.0.0.5:8080", c, "::ffff:10.0.0.5"));  // from a dual-stack socket
  c.host = "0.0.0.0";
  EXPECT_FALSE(host_allowed("0.0.0.0:8080", c, ""));
  c.host = "127.0.0.2";
  EXPECT_TRUE(host_allowed("127.0.0.2:8080", c, ""));
  c.allowed_hosts = {"olivia.lab:443"};
  EXPECT_TRUE(host_allowed("olivia.lab", c, ""));  // behind a TLS proxy: the default port
  EXPECT_FALSE(host_allowed("olivia.lab:8080", c, ""));
}

TEST(Loopback, AllowedHostsComeFromFlagsAndTheEnvironment) {
  using olivia::server::parse_config;
  auto r = parse_config({"--allowed-host", "a.lab", "--allowed-host=b.lab:8080", "--check-host", "on"},
                        {{"OLIVIA_ALLOWED_HOSTS", "c.lab, d.lab:1"}});
  EXPECT_TRUE(r.errors.empty()) << r.errors.front();
  EXPECT_EQ(r.config.allowed_hosts, (std::vector<std::string>{"c.lab", "d.lab:1", "a.lab", "b.lab:8080"}));
  EXPECT_TRUE(r.config.check_host);
  auto bad = parse_config({"--allowed-host", "a b", "--check-host", "maybe"}, {});
  ASSERT_EQ(bad.errors.size(), 2u);
  EXPECT_NE(bad.errors[0].find("--allowed-host"), std::string::npos) << bad.errors[0];
  EXPECT_NE(bad.errors[1].find("--check-host"), std::string::npos) << bad.errors[1];
}

}  // namespace
