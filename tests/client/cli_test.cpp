// The olivia executable: help, exit codes.
#include <gtest/gtest.h>

#include "olivia/version.hpp"
#include "process.hpp"
#include "test_support.hpp"

namespace {

std::string olivia_exe() { return (olivia::test::binary_dir() / "client" / "olivia").string(); }

TEST(Cli, HelpListsCommandsAndExitCodes) {
  auto [rc, out] = olivia::test::run_capture(olivia_exe(), {"--help"});
  EXPECT_EQ(rc, 0);
  EXPECT_NE(out.find("usage: olivia <command>"), std::string::npos);
  EXPECT_NE(out.find("exit codes"), std::string::npos);
  EXPECT_NE(out.find("commands:"), std::string::npos);
}

TEST(Cli, VersionPrintsTheProjectVersionAndCommit) {
  auto [rc, out] = olivia::test::run_capture(olivia_exe(), {"--version"});
  EXPECT_EQ(rc, 0);
  EXPECT_EQ(out, std::string("olivia ") + olivia::kVersion + " (commit " + olivia::kGitCommit + ")\n");
}

TEST(Cli, UnknownCommandIsAUsageError) {
  auto [rc, out] = olivia::test::run_capture(olivia_exe(), {"no-such-command"});
  EXPECT_EQ(rc, 2);
}

TEST(Cli, NoArgumentsIsAUsageError) {
  auto [rc, out] = olivia::test::run_capture(olivia_exe(), {});
  EXPECT_EQ(rc, 2);
  EXPECT_NE(out.find("usage"), std::string::npos);
}

}  // namespace
