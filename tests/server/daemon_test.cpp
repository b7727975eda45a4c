// The oliviad executable itself: --help, bad configuration, graceful SIGTERM.
#include <gtest/gtest.h>

#include <thread>
#include <httplib.h>
#include <signal.h>

#include <nlohmann/json.hpp>

#include "olivia/version.hpp"
#include "process.hpp"
#include "test_support.hpp"

namespace {

using olivia::test::ChildProcess;

std::string oliviad() { return (olivia::test::binary_dir() / "server" / "oliviad").string(); }

TEST(Daemon, HelpListsEveryOptionAndTheTokenCommand) {
  auto [rc, out] = olivia::test::run_capture(oliviad(), {"--help"});
  EXPECT_EQ(rc, 0);
  for (const char* s : {"--listen", "--data", "--model", "--tokens", "--threads", "--log-level",
                        "--max-body-bytes", "OLIVIA_LISTEN", "token create"}) {
    EXPECT_NE(out.find(s), std::string::npos) << s;
  }
}

TEST(Daemon, VersionPrintsTheProjectVersionAndCommit) {
  auto [rc, out] = olivia::test::run_capture(oliviad(), {"--version"});
  EXPECT_EQ(rc, 0);
  EXPECT_EQ(out, std::string("oliviad ") + olivia::kVersion + " (commit " + olivia::kGitCommit + ")\n");
  auto [rc2, help] = olivia::test::run_capture(oliviad(), {"--help"});
  EXPECT_NE(help.find("--version"), std::string::npos);
  for (const char* s : {"--allowed-host", "--check-host", "OLIVIA_ALLOWED_HOSTS"}) {
    EXPECT_NE(help.find(s), std::string::npos) << s;
  }
}

TEST(Daemon, BadConfigurationExitsTwoListingEveryProblem) {
  ChildProcess p(oliviad(), {"--threads", "0", "--log-level", "x"});
  EXPECT_EQ(p.wait(std::chrono::seconds(10)), 2);
  EXPECT_NE(p.output().find("--threads"), std::string::npos);
  EXPECT_NE(p.output().find("--log-level"), std::string::npos);
  EXPECT_NE(p.output().find("2 problem(s)"), std::string::npos) << p.output();
}

TEST(Daemon, SigtermDrainsAndExitsZero) {
  olivia::test::TempDir dir;
  ChildProcess p(oliviad(), {"--listen", "127.0.0.1:0", "--data", (dir / "var").string()});
  auto line = p.wait_for_line("\"listening\"", std::chrono::seconds(20));
  ASSERT_FALSE(line.empty()) << p.output();
  const int port = nlohmann::json::parse(line)["port"];
  httplib::Client c("127.0.0.1", port);
  auto h = c.Get("/healthz");
  ASSERT_TRUE(h);
  EXPECT_EQ(h->status, 200);
  // One JSON log line per request.
  auto req = p.wait_for_line("\"msg\":\"request\"", std::chrono::seconds(5));
  ASSERT_FALSE(req.empty());
  auto j = nlohmann::json::parse(req);
  EXPECT_EQ(j["path"], "/healthz");
  EXPECT_EQ(j["status"], 200);
  // Drain a ready daemon: shutdown joins a model load still in progress (the bundled
  // model's bank of 256 captions takes 20-35 s to embed under ASan on 2 cores).
  for (int i = 0; i < 1800; ++i) {
    auto r = c.Get("/readyz");
    if (r && r->status == 200) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  p.signal(SIGTERM);
  EXPECT_EQ(p.wait(std::chrono::seconds(10)), 0) << p.output();
  EXPECT_NE(p.output().find("\"stopped\""), std::string::npos);
}

TEST(Daemon, TokenCreatePrintsOnceAndStoresOnlyTheHash) {
  olivia::test::TempDir dir;
  auto data = (dir / "var").string();
  auto [rc, out] = olivia::test::run_capture(oliviad(), {"token", "create", "--role", "robot", "--name", "r1", "--data", data});
  ASSERT_EQ(rc, 0);
  std::string token = out.substr(0, out.find('\n'));
  EXPECT_EQ(token.rfind("olv_", 0), 0u);
  std::string db = olivia::test::read_file(dir / "var" / "olivia.db");
  std::string wal;
  try {
    wal = olivia::test::read_file(dir / "var" / "olivia.db-wal");
  } catch (...) {
  }
  EXPECT_EQ(db.find(token), std::string::npos);
  EXPECT_EQ(wal.find(token), std::string::npos);
  auto [rc2, listing] = olivia::test::run_capture(oliviad(), {"token", "list", "--data", data});
  EXPECT_EQ(rc2, 0);
  EXPECT_NE(listing.find("r1"), std::string::npos);
  EXPECT_EQ(listing.find(token), std::string::npos);
}

}  // namespace
