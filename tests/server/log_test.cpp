// The access log and request ids (issue 17, item 6), on the real oliviad: sample:N (the
// default, N = 100) writes every error and 1 in N successful requests, errors only the
// errors, all every request; request ids differ between two runs of the daemon.
#include <gtest/gtest.h>
#include <httplib.h>
#include <signal.h>

#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "olivia/server/log.hpp"
#include "process.hpp"
#include "test_support.hpp"

namespace olivia::server {
namespace {

using nlohmann::json;
using olivia::test::ChildProcess;
using std::chrono::seconds;

std::string oliviad() { return (olivia::test::binary_dir() / "server" / "oliviad").string(); }

// One oliviad on 127.0.0.1 (the bundled default model) whose stderr the test reads.
class Daemon {
 public:
  Daemon(const std::filesystem::path& data, const std::vector<std::string>& extra = {}) {
    std::vector<std::string> args = {"--listen", "127.0.0.1:0", "--data", data.string()};
    args.insert(args.end(), extra.begin(), extra.end());
    proc_ = std::make_unique<ChildProcess>(oliviad(), args);
    const auto line = proc_->wait_for_line("\"listening\"", seconds(60));
    if (line.empty()) throw std::runtime_error("oliviad did not start: " + proc_->output());
    port_ = json::parse(line)["port"].get<int>();
  }
  ~Daemon() {
    proc_->signal(SIGTERM);
    proc_->wait(seconds(20));
  }
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  httplib::Result get(const std::string& path, const httplib::Headers& h = {}) const {
    httplib::Client c("127.0.0.1", port_);
    c.set_read_timeout(10, 0);
    return c.Get(path.c_str(), h);
  }
  // The "request" lines logged up to and including that of a final GET /test-end (a
  // 404, so logged in every mode); requests are answered after their line is written.
  std::vector<json> request_lines() {
    EXPECT_EQ(get("/test-end")->status, 404);
    EXPECT_FALSE(proc_->wait_for_line("/test-end", seconds(10)).empty()) << proc_->output();
    std::vector<json> out;
    std::istringstream in(proc_->output());
    for (std::string line; std::getline(in, line);) {
      auto j = json::parse(line, nullptr, false);
      if (j.is_object() && j.value("msg", "") == "request") out.push_back(std::move(j));
    }
    return out;
  }

 private:
  std::unique_ptr<ChildProcess> proc_;
  int port_ = 0;
};

int count_status(const std::vector<json>& lines, bool errors) {
  int n = 0;
  for (const auto& l : lines) n += (l["status"].get<int>() >= 400) == errors ? 1 : 0;
  return n;
}

TEST(AccessLog, TheWeightFollowsThePolicy) {
  const AccessLog all{AccessLog::Mode::kAll, 1}, errors{AccessLog::Mode::kErrors, 1},
      sample3{AccessLog::Mode::kSample, 3};
  for (std::uint64_t n = 0; n < 4; ++n) {
    EXPECT_EQ(access_log_weight(all, 200, n), 1u);
    EXPECT_EQ(access_log_weight(all, 503, n), 1u);
    EXPECT_EQ(access_log_weight(errors, 200, n), 0u);
    EXPECT_EQ(access_log_weight(errors, 304, n), 0u);
    EXPECT_EQ(access_log_weight(errors, 404, n), 1u);
    EXPECT_EQ(access_log_weight(sample3, 500, n), 1u);  // every error, whatever the count
    EXPECT_EQ(access_log_weight(sample3, 201, n), n % 3 == 0 ? 3u : 0u);  // the 1st, 4th, ...: each stands for 3
  }
}

TEST(AccessLog, ByDefaultEveryErrorAndOneSuccessInAHundredAreLogged) {
  olivia::test::TempDir dir("olivia-log");
  Daemon d(dir / "var");
  for (int i = 0; i < 5; ++i) ASSERT_EQ(d.get("/healthz")->status, 200);
  ASSERT_EQ(d.get("/v1/nothing-1")->status, 404);
  ASSERT_EQ(d.get("/healthz")->status, 200);
  ASSERT_EQ(d.get("/v1/nothing-2")->status, 404);
  const auto lines = d.request_lines();
  ASSERT_EQ(count_status(lines, false), 1) << ::testing::PrintToString(lines);
  EXPECT_EQ(count_status(lines, true), 3);
  // The first success is written and says how many requests it stands for.
  const auto& ok = lines.front();
  EXPECT_EQ(ok["status"], 200);
  EXPECT_EQ(ok["sample"], 100);
  for (const auto& l : lines) {
    if (l["status"].get<int>() >= 400) {
      EXPECT_FALSE(l.contains("sample")) << l.dump();
    }
  }
}

TEST(AccessLog, ErrorsModeLogsOnlyErrorsAndAllModeEverything) {
  olivia::test::TempDir dir("olivia-log");
  {
    Daemon d(dir / "var", {"--access-log", "errors"});
    for (int i = 0; i < 3; ++i) ASSERT_EQ(d.get("/healthz")->status, 200);
    ASSERT_EQ(d.get("/v1/nothing")->status, 404);
    const auto lines = d.request_lines();
    EXPECT_EQ(count_status(lines, false), 0) << ::testing::PrintToString(lines);
    EXPECT_EQ(count_status(lines, true), 2);
  }
  {
    Daemon d(dir / "var", {"--access-log", "all"});
    for (int i = 0; i < 3; ++i) ASSERT_EQ(d.get("/healthz")->status, 200);
    const auto lines = d.request_lines();
    EXPECT_EQ(count_status(lines, false), 3) << ::testing::PrintToString(lines);
    EXPECT_EQ(count_status(lines, true), 1);
    for (const auto& l : lines) EXPECT_FALSE(l.contains("sample")) << l.dump();
  }
  {
    Daemon d(dir / "var", {"--access-log", "sample:2"});
    for (int i = 0; i < 5; ++i) ASSERT_EQ(d.get("/healthz")->status, 200);
    const auto lines = d.request_lines();
    EXPECT_EQ(count_status(lines, false), 3) << ::testing::PrintToString(lines);  // the 1st, 3rd and 5th
    for (const auto& l : lines) {
      if (l["status"] == 200) {
        EXPECT_EQ(l["sample"], 2);
      }
    }
  }
}

// 16 lower-case hex digits, '-', at least 6 decimal-or-hex digits (std::regex is avoided:
// GCC 12 warns inside <regex> under the asan preset).
bool request_id_shaped(const std::string& id) {
  auto hex = [](char c) { return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'); };
  if (id.size() < 23 || id[16] != '-') return false;
  for (std::size_t i = 0; i < id.size(); ++i)
    if (i != 16 && !hex(id[i])) return false;
  return true;
}

TEST(RequestIds, DifferAcrossRestartsAndMatchTheLog) {
  olivia::test::TempDir dir("olivia-log");
  std::vector<std::string> firsts;
  for (int run = 0; run < 2; ++run) {
    Daemon d(dir / "var", {"--access-log", "all"});
    const auto a = d.get("/healthz"), b = d.get("/healthz");
    const auto ida = a->get_header_value("X-Request-Id"), idb = b->get_header_value("X-Request-Id");
    EXPECT_TRUE(request_id_shaped(ida)) << ida;
    EXPECT_TRUE(request_id_shaped(idb)) << idb;
    EXPECT_NE(ida, idb);
    EXPECT_EQ(ida.substr(0, 16), idb.substr(0, 16)) << "one prefix per run";
    // A client's own (sane) id is kept, so a trace spans the robot and the daemon.
    EXPECT_EQ(d.get("/healthz", {{"X-Request-Id", "robot-7.trace_42"}})->get_header_value("X-Request-Id"),
              "robot-7.trace_42");
    const auto lines = d.request_lines();
    ASSERT_GE(lines.size(), 3u);
    EXPECT_EQ(lines[0]["request_id"], ida);
    EXPECT_EQ(lines[1]["request_id"], idb);
    EXPECT_EQ(lines[2]["request_id"], "robot-7.trace_42");
    firsts.push_back(ida);
  }
  // The same data directory, the same first request: a counter alone gave 00000001 twice.
  EXPECT_NE(firsts[0], firsts[1]);
  EXPECT_NE(firsts[0].substr(0, 16), firsts[1].substr(0, 16));
}

}  // namespace
}  // namespace olivia::server
