#include "olivia/server/config.hpp"

#include <gtest/gtest.h>

#include <set>

namespace olivia::server {
namespace {

TEST(Config, DefaultsAreValidAndLoopback) {
  auto r = parse_config({}, {});
  EXPECT_TRUE(r.errors.empty());
  EXPECT_EQ(r.config.host, "127.0.0.1");
  EXPECT_EQ(r.config.port, 8080);
  EXPECT_TRUE(r.config.loopback());
}

TEST(Config, ReportsEveryBadValueAtOnce) {
  auto r = parse_config({"--listen", "nohostport", "--threads", "0", "--log-level", "loud",
                         "--max-k", "abc", "--bogus=1", "--llu-sample", "1.5"},
                        {});
  ASSERT_EQ(r.errors.size(), 6u) << ::testing::PrintToString(r.errors);
  auto has = [&](const std::string& needle) {
    for (const auto& e : r.errors)
      if (e.find(needle) != std::string::npos) return true;
    return false;
  };
  EXPECT_TRUE(has("--listen"));
  EXPECT_TRUE(has("--threads: 0 is out of range"));
  EXPECT_TRUE(has("--log-level"));
  EXPECT_TRUE(has("--max-k: 'abc' is not a number"));
  EXPECT_TRUE(has("--bogus: unknown option"));
  EXPECT_TRUE(has("--llu-sample"));
}

TEST(Config, FlagsOverrideEnvironmentAndBothForms) {
  auto r = parse_config({"--threads=3", "--listen", "0.0.0.0:9000"},
                        {{"OLIVIA_THREADS", "5"}, {"OLIVIA_MAX_K", "7"}});
  ASSERT_TRUE(r.errors.empty()) << ::testing::PrintToString(r.errors);
  EXPECT_EQ(r.config.threads, 3);
  EXPECT_EQ(r.config.max_k, 7);
  EXPECT_EQ(r.config.host, "0.0.0.0");
  EXPECT_EQ(r.config.port, 9000);
  EXPECT_FALSE(r.config.loopback());
}

TEST(Config, PlanWorkersDefaultToOnePerCore) {
  EXPECT_EQ(parse_config({}, {}).config.plan_workers, 0);
  EXPECT_EQ(parse_config({"--plan-workers", "3"}, {}).config.plan_workers, 3);
  EXPECT_EQ(parse_config({}, {{"OLIVIA_PLAN_WORKERS", "2"}}).config.plan_workers, 2);
  EXPECT_FALSE(parse_config({"--plan-workers=-1"}, {}).errors.empty());
  EXPECT_TRUE(parse_config({}, {}).config.plan_pin);
  EXPECT_FALSE(parse_config({"--plan-pin", "off"}, {}).config.plan_pin);
  EXPECT_FALSE(parse_config({}, {{"OLIVIA_PLAN_PIN", "0"}}).config.plan_pin);
  EXPECT_FALSE(parse_config({"--plan-pin=sometimes"}, {}).errors.empty());
}

TEST(Config, BadEnvironmentValuesNameTheVariable) {
  auto r = parse_config({}, {{"OLIVIA_PLAN_QUEUE", "-1"}});
  ASSERT_EQ(r.errors.size(), 1u);
  EXPECT_NE(r.errors[0].find("OLIVIA_PLAN_QUEUE"), std::string::npos);
}

TEST(Config, MissingValueAndMissingPaths) {
  auto r = parse_config({"--model", "/definitely/not/here", "--tokens", "/nope.txt", "--data"}, {});
  EXPECT_EQ(r.errors.size(), 3u) << ::testing::PrintToString(r.errors);
}

TEST(Config, EveryOptionIsDeclaredOnceAndInTheHelp) {
  std::set<std::string> flags, envs;
  const auto help = help_text();
  for (const auto& o : option_table()) {
    EXPECT_TRUE(flags.insert(o.flag).second) << o.flag;
    EXPECT_TRUE(envs.insert(o.env).second) << o.env;
    EXPECT_EQ(o.env.rfind("OLIVIA_", 0), 0u) << o.env;
    EXPECT_FALSE(o.help.empty()) << o.flag;
    EXPECT_NE(help.find(o.flag), std::string::npos) << o.flag;
    EXPECT_NE(help.find(o.env), std::string::npos) << o.env;
  }
  for (const char* required : {"--listen", "--data", "--model", "--tokens", "--threads", "--log-level",
                               "--max-body-bytes", "--max-image-pixels", "--max-lidar-points"}) {
    EXPECT_TRUE(flags.count(required)) << required;
  }
}

TEST(Config, AccessLogIsAllErrorsOrSampleN) {
  auto d = parse_config({}, {});
  EXPECT_EQ(d.config.access_log.mode, AccessLog::Mode::kSample);
  EXPECT_EQ(d.config.access_log.every, 100);
  EXPECT_EQ(access_log_name(d.config.access_log), "sample:100");
  for (const std::string v : {"all", "errors", "sample:1", "sample:7"}) {
    auto r = parse_config({"--access-log", v}, {});
    ASSERT_TRUE(r.errors.empty()) << v << ": " << ::testing::PrintToString(r.errors);
    EXPECT_EQ(access_log_name(r.config.access_log), v);
  }
  EXPECT_EQ(parse_config({}, {{"OLIVIA_ACCESS_LOG", "errors"}}).config.access_log.mode, AccessLog::Mode::kErrors);
  for (const std::string v : {"sample:0", "sample:", "sample:x", "sample:-3", "some", "ALL", ""}) {
    auto r = parse_config({"--access-log", v}, {});
    ASSERT_EQ(r.errors.size(), 1u) << v;
    EXPECT_EQ(r.errors[0].rfind("--access-log: ", 0), 0u) << r.errors[0];
  }
}

TEST(Config, HelpIsNotAnError) {
  auto r = parse_config({"--help"}, {});
  EXPECT_TRUE(r.help);
  EXPECT_TRUE(r.errors.empty());
}

}  // namespace
}  // namespace olivia::server
