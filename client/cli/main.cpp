// olivia: the command-line tool. Local tools (sim, train, eval, embed, bench) and
// remote commands against a running oliviad. Each command is in cmd_<name>.cpp.
#include <algorithm>
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "command.hpp"
#include "olivia/model/error.hpp"
#include "olivia/version.hpp"

namespace olivia::cli {

std::vector<Command>& registry() {
  static std::vector<Command> commands;
  return commands;
}

bool register_command(Command c) {
  registry().push_back(std::move(c));
  return true;
}

bool wants_help(const std::vector<std::string>& args) {
  return std::any_of(args.begin(), args.end(),
                     [](const std::string& a) { return a == "--help" || a == "-h"; });
}

static void print_help() {
  auto cmds = registry();
  std::sort(cmds.begin(), cmds.end(), [](auto& a, auto& b) { return a.name < b.name; });
  std::printf(
      "usage: olivia <command> [options]\n"
      "       olivia <command> --help\n"
      "       olivia --version\n\n"
      "OLiVia-Nav tools: local commands work on files, remote ones talk to an oliviad.\n\n"
      "commands:\n");
  for (const auto& c : cmds) std::printf("  %-10s %s\n", c.name.c_str(), c.summary.c_str());
  std::printf(
      "\nexit codes:\n"
      "  0  success\n"
      "  1  the operation failed\n"
      "  2  bad command line\n"
      "  3  server unreachable or not ready\n"
      "  4  the server rejected the request (4xx)\n");
}

}  // namespace olivia::cli

int main(int argc, char** argv) {
  using namespace olivia::cli;
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h" ||
      std::string(argv[1]) == "help") {
    print_help();
    return argc < 2 ? kExitUsage : kExitOk;
  }
  if (std::string(argv[1]) == "--version") {
    std::printf("olivia %s (commit %s)\n", olivia::kVersion, olivia::kGitCommit);
    return kExitOk;
  }
  const std::string name = argv[1];
  std::vector<std::string> args(argv + 2, argv + argc);
  for (const auto& c : registry()) {
    if (c.name != name) continue;
    if (wants_help(args)) {
      std::printf("%s\n", c.usage.c_str());
      return kExitOk;
    }
    try {
      return c.run(args);
    } catch (const olivia::Error& e) {
      std::fprintf(stderr, "olivia %s: %s\n", name.c_str(), e.what());
      return e.kind() == olivia::ErrorKind::kInvalidArgument ? kExitUsage : kExitFailure;
    } catch (const std::exception& e) {
      std::fprintf(stderr, "olivia %s: %s\n", name.c_str(), e.what());
      return kExitFailure;
    }
  }
  std::fprintf(stderr, "olivia: unknown command '%s' (see olivia --help)\n", name.c_str());
  return kExitUsage;
}
