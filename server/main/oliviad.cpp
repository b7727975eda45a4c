// oliviad: the OLiVia-Nav planning daemon. Parses the configuration, then either
// manages API tokens (`oliviad token ...`) or serves (server/src/http_server.cpp).
#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

#include "olivia/server/token_command.hpp"
#include "olivia/server/config.hpp"
#include "olivia/server/http_server.hpp"
#include "olivia/version.hpp"

int main(int argc, char** argv) {
  using namespace olivia::server;
  std::vector<std::string> args(argv + 1, argv + argc);
  if (!args.empty() && args[0] == "token") {
    return run_token_command(std::vector<std::string>(args.begin() + 1, args.end()));
  }
  if (std::find(args.begin(), args.end(), "--version") != args.end()) {
    std::printf("oliviad %s (commit %s)\n", olivia::kVersion, olivia::kGitCommit);
    return 0;
  }
  auto parsed = parse_config(args, process_environment());
  if (parsed.help) {
    std::fputs(help_text().c_str(), stdout);
    return 0;
  }
  if (!parsed.errors.empty()) {
    for (const auto& e : parsed.errors) std::fprintf(stderr, "oliviad: %s\n", e.c_str());
    std::fprintf(stderr, "oliviad: %zu problem(s) with the configuration; see --help\n", parsed.errors.size());
    return 2;
  }
  try {
    return run_daemon(parsed.config);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "oliviad: %s\n", e.what());
    return 1;
  }
}
