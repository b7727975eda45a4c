// The olivia executable: help, exit codes, usage errors, bash completion. (The SHA-256
// that `olivia train` records for its data sets is olivia_base's: tests/model/base_test.cpp.)
#include <gtest/gtest.h>

#include "olivia/version.hpp"
#include "process.hpp"
#include "test_support.hpp"

namespace {

std::string olivia_exe() { return (olivia::test::binary_dir() / "client" / "olivia").string(); }

// Runs a bash line ($OLIVIA is the executable); stdout only unless the line redirects 2>&1.
std::pair<int, std::string> shell(const std::string& line) {
  return olivia::test::run_capture("/bin/bash", {"-c", "OLIVIA='" + olivia_exe() + "'; " + line});
}

bool has(const std::string& text, const std::string& needle) { return text.find(needle) != std::string::npos; }

TEST(Cli, HelpListsCommandsGlobalFlagsAndExitCodes) {
  auto [rc, out] = olivia::test::run_capture(olivia_exe(), {"--help"});
  EXPECT_EQ(rc, 0);
  EXPECT_TRUE(has(out, "Usage: olivia [options] <command>")) << out;
  EXPECT_TRUE(has(out, "exit codes")) << out;
  EXPECT_TRUE(has(out, "commands:")) << out;
  for (const char* word : {"train", "jobs", "completion", "--server", "--token-file", "OLIVIA_TOKEN"})
    EXPECT_TRUE(has(out, word)) << word << " missing from\n" << out;
  // A command's help: its options with their defaults; `olivia help train` is the same.
  std::tie(rc, out) = olivia::test::run_capture(olivia_exe(), {"train", "--help"});
  EXPECT_EQ(rc, 0);
  EXPECT_TRUE(has(out, "--epochs-tpn")) << out;
  EXPECT_TRUE(has(out, "=40")) << "the TPN's default epochs\n" << out;
  EXPECT_EQ(olivia::test::run_capture(olivia_exe(), {"help", "train"}), std::make_pair(0, out));
  // Sub-subcommands have their own help.
  std::tie(rc, out) = olivia::test::run_capture(olivia_exe(), {"jobs", "watch", "--help"});
  EXPECT_EQ(rc, 0);
  EXPECT_TRUE(has(out, "Usage: olivia jobs watch [options] ID")) << out;
}

TEST(Cli, VersionPrintsTheProjectVersionAndCommit) {
  const std::string expected = std::string("olivia ") + olivia::kVersion + " (commit " + olivia::kGitCommit + ")\n";
  auto [rc, out] = olivia::test::run_capture(olivia_exe(), {"--version"});
  EXPECT_EQ(rc, 0);
  EXPECT_EQ(out, expected);
  // After a command too (the global flags fall through).
  EXPECT_EQ(olivia::test::run_capture(olivia_exe(), {"models", "list", "--version"}), std::make_pair(0, expected));
}

TEST(Cli, UnknownCommandIsAUsageError) {
  auto [rc, out] = shell("\"$OLIVIA\" no-such-command 2>&1");
  EXPECT_EQ(rc, 2);
  EXPECT_TRUE(has(out, "unknown command 'no-such-command'")) << out;
  EXPECT_EQ(shell("\"$OLIVIA\" jobs 2>&1").first, 2);  // a group needs its subcommand
}

TEST(Cli, NoArgumentsIsAUsageError) {
  auto [rc, out] = olivia::test::run_capture(olivia_exe(), {});
  EXPECT_EQ(rc, 2);
  EXPECT_TRUE(has(out, "Usage: olivia")) << out;
}

TEST(Cli, UsageErrorsExit2NamingTheOption) {
  // A bad number: no longer "olivia train: stoi" and exit 1.
  auto [rc, out] = shell("\"$OLIVIA\" train --epochs-tpn x 2>&1");
  EXPECT_EQ(rc, 2) << out;
  EXPECT_TRUE(has(out, "--epochs-tpn")) << out;
  EXPECT_FALSE(has(out, "stoi")) << out;
  // Out of range, not one of the choices, unknown, missing.
  std::tie(rc, out) = shell("\"$OLIVIA\" train --data . --out /nonexistent/x --threads 0 2>&1");
  EXPECT_EQ(rc, 2) << out;
  EXPECT_TRUE(has(out, "--threads")) << out;
  std::tie(rc, out) = shell("\"$OLIVIA\" train --data . --out /nonexistent/x --stage nope 2>&1");
  EXPECT_EQ(rc, 2) << out;
  EXPECT_TRUE(has(out, "--stage")) << out;
  std::tie(rc, out) = shell("\"$OLIVIA\" sim generate --out /nonexistent/x --bogus 2>&1");
  EXPECT_EQ(rc, 2) << out;
  EXPECT_TRUE(has(out, "--bogus")) << out;
  std::tie(rc, out) = shell("\"$OLIVIA\" train --out /nonexistent/x 2>&1");
  EXPECT_EQ(rc, 2) << out;
  EXPECT_TRUE(has(out, "--data")) << out;
  std::tie(rc, out) = shell("\"$OLIVIA\" eval --seeds 9..3 2>&1");
  EXPECT_EQ(rc, 2) << out;
  EXPECT_TRUE(has(out, "--seeds")) << out;
  std::tie(rc, out) = shell("\"$OLIVIA\" jobs get 0 2>&1");
  EXPECT_EQ(rc, 2) << out;
  EXPECT_TRUE(has(out, "ID")) << out;
  EXPECT_EQ(shell("\"$OLIVIA\" eval --ablation x=/tmp 2>&1").first, 2);  // a tables flag without --table1/2
}

TEST(Cli, BashCompletionComesFromTheCommandTree) {
  auto [rc, script] = olivia::test::run_capture(olivia_exe(), {"completion", "bash"});
  ASSERT_EQ(rc, 0);
  EXPECT_TRUE(has(script, "complete -o default -o bashdefault -F _olivia olivia")) << script;
  EXPECT_TRUE(has(script, "--epochs-tpn")) << script;
  EXPECT_TRUE(has(script, "\" jobs watch\"")) << script;
  // Sourced in bash: subcommands, a command's options, the global flags after a command.
  const std::string complete = "source <(\"$OLIVIA\" completion bash); _olivia; echo \"${COMPREPLY[*]}\"";
  auto [rc1, subs] = shell("COMP_WORDS=(olivia jobs wa); COMP_CWORD=2; " + complete);
  EXPECT_EQ(rc1, 0);
  EXPECT_EQ(subs, "watch\n");
  auto [rc2, opts] = shell("COMP_WORDS=(olivia --server URL train --epochs-t); COMP_CWORD=4; " + complete);
  EXPECT_EQ(rc2, 0);
  EXPECT_EQ(opts, "--epochs-tpn --epochs-tsm\n");
  auto [rc3, global] = shell("COMP_WORDS=(olivia models list --token-f); COMP_CWORD=3; " + complete);
  EXPECT_EQ(rc3, 0);
  EXPECT_EQ(global, "--token-file\n");
  EXPECT_EQ(shell("\"$OLIVIA\" completion zsh 2>&1").first, 2);
}

}  // namespace
