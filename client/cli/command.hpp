// The `olivia` CLI's command registry. Each command lives in its own file
// client/cli/cmd_<name>.cpp and registers itself with OLIVIA_CLI_COMMAND, so
// commands are added without touching a shared list.
#pragma once

#include <functional>
#include <string>
#include <vector>

namespace olivia::cli {

// argv excludes the program and the command name: `olivia embed --model X` gives {"--model", "X"}.
using CommandFn = std::function<int(const std::vector<std::string>& args)>;

struct Command {
  std::string name;     // "embed", "bench", "sim", "train", "eval", "plan", ...
  std::string summary;  // one line for `olivia --help`
  std::string usage;    // full help for `olivia <name> --help`
  CommandFn run;
};

// Exit codes, documented in `olivia --help` and the README.
enum ExitCode : int {
  kExitOk = 0,
  kExitFailure = 1,       // the operation failed (server error, training diverged, ...)
  kExitUsage = 2,         // bad command line
  kExitUnavailable = 3,   // the server could not be reached or was not ready
  kExitRejected = 4,      // the server answered with a 4xx error
};

std::vector<Command>& registry();
bool register_command(Command c);

// Small argument helpers shared by commands.
// Returns true when args contains --help or -h.
bool wants_help(const std::vector<std::string>& args);

}  // namespace olivia::cli

#define OLIVIA_CLI_CONCAT2(a, b) a##b
#define OLIVIA_CLI_CONCAT(a, b) OLIVIA_CLI_CONCAT2(a, b)
// OLIVIA_CLI_COMMAND("name", "summary", "usage", fn)
#define OLIVIA_CLI_COMMAND(name, summary, usage, fn)                    \
  static const bool OLIVIA_CLI_CONCAT(olivia_cli_registered_, __LINE__) = \
      ::olivia::cli::register_command({name, summary, usage, fn})
