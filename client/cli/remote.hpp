// Shared by the remote commands of `olivia` (plan, retrieve, images, captions, jobs,
// models): the global flags (--server, --token, --token-file, --timeout, --retries,
// accepted before or after the command), error -> exit code mapping and table output.
// Local commands (embed, bench, sim, ...) do not use it.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "olivia/client/api.hpp"

namespace olivia::cli {

// The global flags, parsed on the root application.
struct GlobalOptions {
  std::string server = "http://127.0.0.1:8080";  // --server, env OLIVIA_SERVER
  std::string token;                              // --token, env OLIVIA_TOKEN
  std::string token_file;                         // --token-file: wins over --token and OLIVIA_TOKEN
  int timeout = 30;                               // --timeout, seconds
  int retries = 3;                                // --retries
};
GlobalOptions& global_options();
void add_global_options(CLI::App& root);
// The token the global flags give: --token-file's first line (trailing newline and
// spaces stripped) when given, else --token / OLIVIA_TOKEN. Empty for none.
std::string global_token();

// The footer of every remote command: where the global flags are, and the exit codes.
extern const char* const kRemoteFooter;

// Adds --json (machine-readable output on stdout) to a remote command.
void add_json_flag(CLI::App* sub, bool& json);

struct Remote {
  client::ClientConfig config;
  bool json = false;
};

// Runs a remote command body with the client configured from the global flags and
// maps failures to the documented exit codes: unreachable or 503 -> 3, other 4xx -> 4,
// other errors -> 1, usage -> 2. With --json the error is also printed on stdout as
// {"error": {"code", "type", "message"}}.
int run_remote(const std::string& command, bool json, const std::function<int(Remote&)>& body);

// Output helpers.
void print_json(const nlohmann::json& j);  // pretty, one document, on stdout
void print_table(const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows);
std::string shorten(const std::string& s, std::size_t max);
std::string fixed(double v, int decimals);
// "[#########.........]  45%": width characters between the brackets.
std::string progress_bar(double fraction, int width);
// "-" reads stdin.
std::string read_input(const std::string& path);
void write_output(const std::string& path, const std::string& bytes);  // "-" or "" = stdout

}  // namespace olivia::cli
