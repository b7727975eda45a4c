// The remote commands of `olivia` as a child process: --json output and the
// documented exit codes (0 ok, 1 failed, 2 usage, 3 unreachable, 4 rejected), against
// the real daemon where it has the route and the API.md stand-in otherwise.
#include <gtest/gtest.h>

#include <fstream>

// Eigen (through app.hpp) before httplib.h: httplib pulls in <resolv.h>, whose `_res`
// macro breaks Eigen's headers when they come second.
#include "olivia/server/app.hpp"
#include "../server/server_fixture.hpp"
#include "fake_api.hpp"
#include "process.hpp"
#include "test_support.hpp"

namespace {

using nlohmann::json;
using olivia::test::run_capture;

std::string olivia_exe() { return (olivia::test::binary_dir() / "client" / "olivia").string(); }

std::pair<int, std::string> olivia(const std::vector<std::string>& args) { return run_capture(olivia_exe(), args); }

// Runs a shell line (for stdin and stderr redirections); $OLIVIA is the executable.
std::pair<int, std::string> shell(const std::string& line) {
  return run_capture("/bin/sh", {"-c", "OLIVIA='" + olivia_exe() + "'; " + line});
}

json parse(const std::string& out) {
  auto j = json::parse(out, nullptr, false);
  EXPECT_FALSE(j.is_discarded()) << "not JSON: " << out;
  return j;
}

class RemoteCli : public ::testing::Test {
 protected:
  olivia::test::FakeApi fake;
  olivia::test::TempDir dir{"olivia-cli"};
  std::vector<std::string> with_server(std::vector<std::string> args) {
    args.insert(args.end(), {"--server", fake.url(), "--retries", "0"});
    return args;
  }
  void SetUp() override {
    std::ofstream(dir / "frame.png", std::ios::binary) << std::string("\x89PNG\r\n\x1a\nxx", 10);
    std::ofstream(dir / "scan.json") << "[[1,0,0.2],[2,1,0.3]]";
  }
};

TEST_F(RemoteCli, PlanJsonHasFiveTrajectoriesAndTheGoalIsSent) {
  auto [rc, out] = olivia(with_server({"plan", "--image", (dir / "frame.png").string(), "--lidar",
                                       (dir / "scan.json").string(), "--goal", "4,0.5,0.1", "--json"}));
  ASSERT_EQ(rc, 0) << out;
  auto j = parse(out);
  EXPECT_EQ(j["trajectories"].size(), 5u);
  EXPECT_EQ(j["selected"], 2);
  EXPECT_DOUBLE_EQ(j["control"]["v"].get<double>(), 0.42);
  EXPECT_DOUBLE_EQ(j["echo_goal"]["phi"].get<double>(), 0.1);
  EXPECT_EQ(j["echo_lidar"]["points"].size(), 2u);
}

TEST_F(RemoteCli, PlanTableMarksTheSelectedTrajectory) {
  auto [rc, out] = olivia(with_server({"plan", "--image", (dir / "frame.png").string(), "--lidar",
                                       (dir / "scan.json").string(), "--goal", "4,0.5,0"}));
  ASSERT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("SEL  K  SCORE"), std::string::npos) << out;
  EXPECT_NE(out.find("*    2  0.710"), std::string::npos) << out;
  EXPECT_NE(out.find("v=0.420"), std::string::npos) << out;
}

TEST_F(RemoteCli, UsageErrorsExit2) {
  EXPECT_EQ(olivia(with_server({"plan", "--image", "x.png"})).first, 2);
  EXPECT_EQ(olivia(with_server({"plan", "--image", (dir / "frame.png").string(), "--lidar",
                                (dir / "scan.json").string(), "--goal", "4"}))
                .first,
            2);  // x,y[,phi]: phi is optional, y is not
  EXPECT_EQ(olivia(with_server({"plan", "--image", (dir / "frame.png").string(), "--lidar",
                                (dir / "scan.json").string(), "--goal", "4,0.5", "--velocity", "0.5"}))
                .first,
            2);
  EXPECT_EQ(olivia(with_server({"captions", "review", "--id", "1"})).first, 2);
  EXPECT_EQ(olivia(with_server({"captions", "review", "--id", "1", "--accept", "--reject"})).first, 2);
  EXPECT_EQ(olivia(with_server({"jobs", "frobnicate"})).first, 2);
  EXPECT_EQ(olivia(with_server({"models", "list", "--bogus"})).first, 2);
  EXPECT_EQ(olivia({"images"}).first, 2);
}

TEST_F(RemoteCli, UnreachableServerExits3WithAJsonError) {
  int port;
  {
    olivia::test::FakeApi gone;
    port = gone.port();
  }
  auto [rc, out] = olivia({"models", "list", "--server", "http://127.0.0.1:" + std::to_string(port), "--retries",
                           "0", "--json"});
  EXPECT_EQ(rc, 3);
  EXPECT_EQ(parse(out)["error"]["type"], "unreachable");
}

TEST_F(RemoteCli, GlobalFlagsBeforeOrAfterTheCommand) {
  // Nothing listens on port 1: unreachable (3), not a usage error (2).
  auto [rc, out] = olivia({"--server", "http://127.0.0.1:1", "--retries", "0", "jobs", "list", "--json"});
  EXPECT_EQ(rc, 3) << out;
  EXPECT_EQ(parse(out)["error"]["type"], "unreachable");
  EXPECT_EQ(olivia({"jobs", "list", "--server", "http://127.0.0.1:1", "--retries", "0"}).first, 3);
  EXPECT_EQ(olivia({"--server", fake.url(), "--retries", "0", "models", "list"}).first, 0);
  EXPECT_EQ(olivia({"--retries", "x", "models", "list"}).first, 2);
  EXPECT_EQ(olivia({"--bogus", "models", "list"}).first, 2);
}

TEST_F(RemoteCli, TokenFile) {
  fake.required_token = "olv_cli-token-0123456789";
  olivia::test::write_file(dir / "token", "olv_cli-token-0123456789\n");
  olivia::test::write_file(dir / "wrong", "olv_wrong\n");
  EXPECT_EQ(olivia(with_server({"--token-file", (dir / "token").string(), "models", "list"})).first, 0);
  EXPECT_EQ(olivia(with_server({"models", "list", "--token-file", (dir / "wrong").string()})).first, 4);
  // The file wins over --token and OLIVIA_TOKEN.
  EXPECT_EQ(olivia(with_server({"models", "list", "--token", "olv_wrong", "--token-file", (dir / "token").string()}))
                .first,
            0);
  EXPECT_EQ(shell("OLIVIA_TOKEN=olv_wrong \"$OLIVIA\" --token-file '" + (dir / "token").string() +
                  "' models list --retries 0 --server " + fake.url())
                .first,
            0);
  EXPECT_EQ(olivia(with_server({"models", "list", "--token-file", (dir / "missing").string()})).first, 2);
  olivia::test::write_file(dir / "empty", "\n");
  EXPECT_EQ(olivia(with_server({"models", "list", "--token-file", (dir / "empty").string()})).first, 2);
}

TEST_F(RemoteCli, RejectedRequestsExit4) {
  auto [rc, out] = olivia(with_server({"captions", "review", "--id", "999", "--accept", "--json"}));
  EXPECT_EQ(rc, 4);
  EXPECT_EQ(parse(out)["error"]["code"], 404);
  fake.required_token = "olv_cli-token-0123456789";
  EXPECT_EQ(olivia(with_server({"models", "list"})).first, 4);
  EXPECT_EQ(olivia(with_server({"models", "list", "--token", "olv_cli-token-0123456789"})).first, 0);
  EXPECT_EQ(shell("OLIVIA_TOKEN=olv_cli-token-0123456789 OLIVIA_SERVER=" + fake.url() +
                  " \"$OLIVIA\" models list --json")
                .first,
            0);
}

TEST_F(RemoteCli, CaptionsReviewNonInteractive) {
  auto [rc, out] = olivia(with_server({"captions", "review", "--id", "1", "--accept", "--json"}));
  ASSERT_EQ(rc, 0) << out;
  EXPECT_EQ(parse(out)["status"], "accepted");
  EXPECT_EQ(fake.caption(1)["status"], "accepted");
  std::tie(rc, out) = olivia(with_server({"captions", "review", "--id", "2", "--edit-long", "Edited long caption",
                                          "--edit-short", "yield", "--json"}));
  ASSERT_EQ(rc, 0) << out;
  EXPECT_EQ(fake.caption(2)["long"], "Edited long caption");
  EXPECT_EQ(fake.caption(2)["short"], "yield");
  EXPECT_EQ(fake.caption(2)["status"], "pending");
  std::tie(rc, out) = olivia(with_server({"captions", "review", "--id", "3", "--reject"}));
  EXPECT_EQ(rc, 0);
  EXPECT_EQ(fake.caption(3)["status"], "rejected");
}

TEST_F(RemoteCli, CaptionsReviewInteractiveKeys) {
  // a: accept caption 1; e: edit caption 2 (new long text, keep short) then accept; r: reject 3.
  auto [rc, out] = shell("printf 'a\\ne\\nA new long caption\\n\\nr\\n' | \"$OLIVIA\" captions review --server " +
                         fake.url() + " --json");
  ASSERT_EQ(rc, 0) << out;
  EXPECT_EQ(fake.caption(1)["status"], "accepted");
  EXPECT_EQ(fake.caption(2)["status"], "accepted");
  EXPECT_EQ(fake.caption(2)["long"], "A new long caption");
  EXPECT_EQ(fake.caption(2)["short"], "keep right");
  EXPECT_EQ(fake.caption(3)["status"], "rejected");
  auto summary = parse(out.substr(out.rfind("{\n")));
  EXPECT_EQ(summary, (json{{"accepted", 1}, {"edited", 1}, {"rejected", 1}, {"skipped", 0}}));
}

TEST_F(RemoteCli, CaptionsReviewQuitsAtQAndAtEndOfInput) {
  auto [rc, out] = shell("printf 's\\nq\\n' | \"$OLIVIA\" captions review --server " + fake.url() + " --json");
  ASSERT_EQ(rc, 0) << out;
  EXPECT_EQ(fake.caption(1)["status"], "pending");
  EXPECT_EQ(fake.caption(2)["status"], "pending");
  EXPECT_NE(out.find("\"skipped\": 1"), std::string::npos) << out;
  std::tie(rc, out) = shell("\"$OLIVIA\" captions review --server " + fake.url() + " </dev/null");
  EXPECT_EQ(rc, 0);
}

TEST_F(RemoteCli, CaptionsImportExportAndList) {
  std::ofstream(dir / "in.jsonl") << "{\"image_id\": 1, \"long\": \"l\", \"short\": \"s\", \"source\": \"operator:al\"}\n";
  auto [rc, out] = olivia(with_server({"captions", "import", (dir / "in.jsonl").string(), "--json"}));
  ASSERT_EQ(rc, 0) << out;
  EXPECT_EQ(parse(out)["results"][0]["status"], "created");
  std::ofstream(dir / "bad.jsonl") << "{\"image_id\": 1, \"long\": \"l\"}\nnot json\n";
  std::tie(rc, out) = olivia(with_server({"captions", "import", (dir / "bad.jsonl").string()}));
  EXPECT_EQ(rc, 1) << "a failed line fails the import";
  EXPECT_NE(out.find("1 ok, 1 failed"), std::string::npos) << out;

  std::tie(rc, out) = olivia(with_server({"captions", "export", "--output", (dir / "out.jsonl").string()}));
  ASSERT_EQ(rc, 0);
  auto text = olivia::test::read_file(dir / "out.jsonl");
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 3);

  std::tie(rc, out) = olivia(with_server({"captions", "list", "--status", "pending", "--limit", "2", "--json"}));
  ASSERT_EQ(rc, 0);
  auto j = parse(out);
  EXPECT_EQ(j["captions"].size(), 2u);
  EXPECT_EQ(j["next_cursor"], "2");
}

TEST_F(RemoteCli, ImagesListAndUpload) {
  auto [rc, out] = olivia(with_server({"images", "list", "--status", "buffered", "--json"}));
  ASSERT_EQ(rc, 0) << out;
  EXPECT_EQ(parse(out)["images"].size(), 1u);
  std::tie(rc, out) = olivia(with_server({"images", "list"}));
  EXPECT_NE(out.find("ID  STATUS"), std::string::npos) << out;
  EXPECT_NE(out.find("jackal-3"), std::string::npos);
  std::tie(rc, out) =
      olivia(with_server({"images", "upload", (dir / "frame.png").string(), "--robot-id", "r2", "--json"}));
  ASSERT_EQ(rc, 0) << out;
  auto j = parse(out);
  EXPECT_EQ(j["images"][0]["mime"], "image/png");
  EXPECT_EQ(j["images"][0]["filename"], "frame.png");
  EXPECT_EQ(j["images"][0]["robot_id"], "r2");
  EXPECT_EQ(olivia(with_server({"images", "get", "404"})).first, 4);
}

TEST_F(RemoteCli, JobsListAndWatchWithAProgressBar) {
  auto [rc, out] = olivia(with_server({"jobs", "list", "--json"}));
  ASSERT_EQ(rc, 0);
  EXPECT_EQ(parse(out)["jobs"][0]["state"], "running");
  // stdout: one JSON line per event, then the final job.
  std::tie(rc, out) = olivia(with_server({"jobs", "watch", "7", "--json"}));
  ASSERT_EQ(rc, 0) << out;
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n') >= 4, true);
  EXPECT_NE(out.find("\"event\":\"progress\""), std::string::npos) << out;
  EXPECT_EQ(parse(out.substr(out.find("{\n")))["state"], "succeeded");
  // stderr: the bar, one line per update when not a terminal.
  olivia::test::FakeApi fresh;
  std::tie(rc, out) = shell("\"$OLIVIA\" jobs watch 7 --server " + fresh.url() + " 2>&1 >/dev/null");
  EXPECT_EQ(rc, 0);
  EXPECT_NE(out.find("[########"), std::string::npos) << out;
  EXPECT_NE(out.find(" 50%"), std::string::npos) << out;
  EXPECT_NE(out.find("100%"), std::string::npos) << out;
  EXPECT_NE(out.find("succeeded"), std::string::npos) << out;
  EXPECT_EQ(olivia(with_server({"jobs", "watch", "8"})).first, 4);
}

TEST_F(RemoteCli, ModelsListAndActivate) {
  auto [rc, out] = olivia(with_server({"models", "list", "--json"}));
  ASSERT_EQ(rc, 0);
  auto j = parse(out);
  ASSERT_EQ(j["models"].size(), 2u);
  EXPECT_TRUE(j["models"][0]["active"].get<bool>());
  std::tie(rc, out) = olivia(with_server({"models", "activate", "v0002"}));
  ASSERT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("active version: v0002"), std::string::npos);
  std::tie(rc, out) = olivia(with_server({"models", "list"}));
  EXPECT_NE(out.find("*       v0002"), std::string::npos) << out;
  EXPECT_EQ(olivia(with_server({"models", "activate", "v9999"})).first, 4);
}

TEST_F(RemoteCli, RetrieveTable) {
  auto [rc, out] = olivia(with_server({"retrieve", "--image", (dir / "frame.png").string(), "--k", "3", "--json"}));
  ASSERT_EQ(rc, 0);
  EXPECT_EQ(parse(out)["results"].size(), 3u);
}

// Against the real daemon: what it serves today.
TEST(RemoteCliDaemon, ExitCodesAgainstTheRealDaemon) {
  olivia::test::ServerFixture srv({}, /*load_model=*/false);
  const std::string url = "http://127.0.0.1:" + std::to_string(srv.port());
  // A route the daemon does not have (yet) or an unknown caption: 404 -> exit 4, typed JSON error.
  auto [rc, out] = olivia({"captions", "get", "987654", "--server", url, "--retries", "0", "--json"});
  EXPECT_EQ(rc, 4);
  EXPECT_EQ(parse(out)["error"]["type"], "not_found");
}

}  // namespace
