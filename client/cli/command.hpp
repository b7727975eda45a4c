// The `olivia` CLI's command registry. Each command lives in its own file
// client/cli/cmd_<name>.cpp and registers itself with OLIVIA_CLI_COMMAND: a function
// that adds its subcommand(s) to the CLI11 application (options with help text,
// defaults, checks) and says, with on_run, what each one does. main.cpp parses the
// command line once and runs the action of the (sub)command given, so commands are
// added without touching a shared list.
#pragma once

#include <CLI/CLI.hpp>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace olivia::cli {

// Exit codes, documented in `olivia --help` and the README.
enum ExitCode : int {
  kExitOk = 0,
  kExitFailure = 1,       // the operation failed (server error, training diverged, ...)
  kExitUsage = 2,         // bad command line
  kExitUnavailable = 3,   // the server could not be reached or was not ready
  kExitRejected = 4,      // the server answered with a 4xx error
};

// Adds one command (and its subcommands) to the root application.
using CommandSetup = std::function<void(CLI::App& root)>;
bool register_command(const std::string& name, CommandSetup setup);
// Adds every registered command to `root`, in name order.
void add_commands(CLI::App& root);

// What runs when `sub` is the last (sub)command on the line; its options are parsed by then.
using Action = std::function<int()>;
void on_run(CLI::App* sub, Action action);
// The action of `app` itself, or null when it has none (a group such as `olivia jobs`).
const Action* action_of(const CLI::App* app);

// "jobs list" for `olivia jobs list`: the chain of subcommands selected under `root`.
std::string command_path(const CLI::App& root);
// The deepest selected subcommand under `root` (root itself when none).
const CLI::App* selected_leaf(const CLI::App& root);

// The whole command line as given, "olivia train --data ...", for model cards.
void set_command_line(int argc, const char* const* argv);
const std::string& command_line();

// A usage error found after parsing (flags that only make sense together, ...): exit 2.
[[noreturn]] void usage_error(const std::string& message);

// Checks shared by commands.
// CLI::ExistingFile and CLI::ExistingDirectory without their "FILE"/"DIR" in --help
// (the options name their value already).
CLI::Validator existing_file();
CLI::Validator existing_dir();
// An id: an integer >= 1.
CLI::Validator id_check();
// A required positional ID (id_check) named ID.
CLI::Option* add_id(CLI::App* sub, std::int64_t& id, const std::string& what);
// A readable regular file, or "-" (stdin).
CLI::Validator file_or_stdin();
// "A" or "A..B" (A <= B), non-negative integers: seed ranges of eval and tables.
CLI::Validator seed_range_check();
// A number >= lo, with a readable message (CLI::NonNegativeNumber prints DBL_MAX).
CLI::Validator at_least(double lo);
// A number in [lo, hi] (CLI::Range prints doubles with six decimals).
CLI::Validator between(double lo, double hi);
struct SeedRange {
  unsigned long long first = 0, last = 0;
};
SeedRange parse_seed_range(const std::string& text);  // text passed seed_range_check

}  // namespace olivia::cli

#define OLIVIA_CLI_CONCAT2(a, b) a##b
#define OLIVIA_CLI_CONCAT(a, b) OLIVIA_CLI_CONCAT2(a, b)
// OLIVIA_CLI_COMMAND("name", setup): setup(CLI::App& root) adds the command `name`.
#define OLIVIA_CLI_COMMAND(name, setup)                                    \
  static const bool OLIVIA_CLI_CONCAT(olivia_cli_registered_, __LINE__) = \
      ::olivia::cli::register_command(name, setup)
