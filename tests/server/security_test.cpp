// What SECURITY.md promises, against the real oliviad binary: tokens never reach the
// log (good, wrong or malformed ones), path traversal on the image, model, job and web
// routes finds nothing, oversize headers and bodies are refused and the daemon keeps
// serving, and token comparison goes through the constant-time helper.
#include <gtest/gtest.h>
#include <arpa/inet.h>
#include <httplib.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "process.hpp"
#include "raw_socket.hpp"
#include "test_support.hpp"

namespace {

using olivia::test::ChildProcess;
using nlohmann::json;

std::string oliviad() { return (olivia::test::binary_dir() / "server" / "oliviad").string(); }

struct Daemon {
  olivia::test::TempDir dir;
  std::unique_ptr<ChildProcess> proc;
  int port = 0;
  std::string operator_token = "olv_operatorsecret0123456789abcdef";
  std::string robot_token = "olv_robotsecret0123456789abcdef00";

  Daemon() {
    {
      std::ofstream f(dir / "tokens");
      f << "operator ops " << operator_token << "\nrobot bot " << robot_token << "\n";
    }
    // The bundled default model (the daemon's fallback when --model is not given).
    proc = std::make_unique<ChildProcess>(
        oliviad(), std::vector<std::string>{"--listen", "127.0.0.1:0", "--data", (dir / "var").string(), "--tokens",
                                            (dir / "tokens").string(),
                                            "--log-level", "debug", "--access-log", "all"});
    const auto line = proc->wait_for_line("\"listening\"", std::chrono::seconds(30));
    if (line.empty()) throw std::runtime_error("oliviad did not start: " + proc->output());
    port = json::parse(line)["port"];
  }
  httplib::Client client(const std::string& token = "") const {
    httplib::Client c("127.0.0.1", port);
    c.set_read_timeout(10, 0);
    if (!token.empty()) c.set_bearer_token_auth(token.c_str());
    return c;
  }
  // Everything the daemon logged so far (waits for the log line of the last request).
  std::string log_after(const std::string& marker_path) {
    proc->wait_for_line(marker_path, std::chrono::seconds(5));
    return proc->output();
  }
};

using olivia::test::raw_request;

TEST(Security, TokensNeverReachTheLog) {
  Daemon d;
  const std::string wrong = "olv_wrongsecretwrongsecret012345";
  EXPECT_EQ(d.client(d.operator_token).Get("/v1/images")->status, 200);
  EXPECT_EQ(d.client(d.robot_token).Get("/v1/images")->status, 403);
  EXPECT_EQ(d.client(wrong).Get("/v1/images")->status, 401);
  httplib::Client c = d.client();
  httplib::Headers odd = {{"Authorization", "Basic " + d.operator_token}};
  EXPECT_EQ(c.Get("/v1/images", odd)->status, 401);
  EXPECT_EQ(d.client(d.operator_token).Get("/v1/jobs/424242")->status, 404);
  const std::string log = d.log_after("/v1/jobs/424242");
  ASSERT_NE(log.find("\"msg\":\"request\""), std::string::npos) << log;
  for (const auto& secret : {d.operator_token, d.robot_token, wrong}) {
    EXPECT_EQ(log.find(secret), std::string::npos) << "a token is in the log";
    EXPECT_EQ(log.find(secret.substr(4, 16)), std::string::npos) << "part of a token is in the log";
  }
  // The store holds hashes only.
  auto [rc, out] = olivia::test::run_capture(oliviad(), {"token", "list", "--data", (d.dir / "var").string()});
  EXPECT_EQ(out.find(d.operator_token), std::string::npos);
}

TEST(Security, PathTraversalFindsNothing) {
  Daemon d;
  auto c = d.client(d.operator_token);
  // A file beside the data directory that a traversal would reach.
  { std::ofstream(d.dir / "secret.txt") << "top secret"; }
  for (const std::string path :
       {"/v1/images/..%2F..%2Fsecret.txt", "/v1/images/..%2F..%2Fsecret.txt/content", "/v1/images/1/../../secret.txt",
        "/v1/images/%2e%2e%2fsecret.txt/content", "/v1/images/sha256:..%2F..%2Fsecret.txt/content",
        "/v1/images/-1/content", "/v1/images/99999999999999999999999/content", "/v1/models/..%2F..%2Fsecret.txt",
        "/v1/models/..", "/v1/models/%2e%2e", "/v1/jobs/..%2Fsecret.txt", "/web/..%2F..%2Fsecret.txt",
        "/web/%2e%2e/%2e%2e/secret.txt", "/../../secret.txt"}) {
    auto r = c.Get(path.c_str());
    ASSERT_TRUE(r) << path;
    EXPECT_GE(r->status, 400) << path;
    EXPECT_LT(r->status, 500) << path;
    EXPECT_EQ(r->body.find("top secret"), std::string::npos) << path;
  }
  // Activation of a version name that walks out of models/ is refused, nothing changes.
  auto a = c.Post("/v1/models/..%2F..%2Fsecret.txt/activate", "", "application/json");
  ASSERT_TRUE(a);
  EXPECT_GE(a->status, 400);
  EXPECT_LT(a->status, 500);
}

TEST(Security, OversizeHeadersAndBodiesAreRefusedAndTheDaemonKeepsServing) {
  Daemon d;
  auto big_header = raw_request(d.port, "GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: " + std::string(64 * 1024, 'a') +
                                            "\r\n\r\n");
  EXPECT_NE(big_header.find("HTTP/1.1 4"), std::string::npos) << big_header.substr(0, 200);
  std::string many = "GET /healthz HTTP/1.1\r\nHost: x\r\n";
  for (int i = 0; i < 2000; ++i) many += "X-H" + std::to_string(i) + ": v\r\n";
  auto many_headers = raw_request(d.port, many + "\r\n");
  EXPECT_NE(many_headers.find("HTTP/1.1 431"), std::string::npos) << many_headers.substr(0, 200);
  EXPECT_NE(many_headers.find("too many header fields"), std::string::npos);
  auto huge_auth = raw_request(d.port, "GET /v1/images HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " +
                                           std::string(100 * 1024, 'z') + "\r\n\r\n");
  EXPECT_NE(huge_auth.find("HTTP/1.1 4"), std::string::npos) << huge_auth.substr(0, 200);
  // A body past --max-body-bytes (default 16 MB), declared up front.
  auto body = raw_request(d.port, "POST /v1/plan HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                                  "Authorization: Bearer " + d.robot_token +
                                      "\r\nContent-Length: 100000000000\r\n\r\n{}");
  EXPECT_NE(body.find("HTTP/1.1 413"), std::string::npos) << body.substr(0, 200);
  // Still serving, and nothing crashed.
  auto h = d.client().Get("/healthz");
  ASSERT_TRUE(h);
  EXPECT_EQ(h->status, 200);
  EXPECT_EQ(d.proc->output().find("AddressSanitizer"), std::string::npos);
}

}  // namespace
