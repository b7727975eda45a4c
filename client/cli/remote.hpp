// Shared by the remote commands of `olivia` (plan, retrieve, images, captions, jobs,
// models): the common flags, a small argument reader, error -> exit code mapping and
// table output. Local commands (embed, bench, sim, ...) do not use it.
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "olivia/client/api.hpp"

namespace olivia::cli {

// The flags every remote command takes; appended to each command's usage.
extern const char* const kRemoteFlagsHelp;

// Reads flags out of a command's arguments. Unknown flags and missing values are
// usage errors (olivia::Error kInvalidArgument -> exit 2).
class Args {
 public:
  explicit Args(std::vector<std::string> args) : args_(std::move(args)) {}
  bool flag(const std::string& name);                           // --json
  std::optional<std::string> value(const std::string& name);    // --image F or --image=F
  std::vector<std::string> values(const std::string& name);     // repeatable
  // Whatever is left: positional arguments. Throws on a leftover --flag.
  std::vector<std::string> positional();
  bool empty() const { return args_.empty(); }

 private:
  std::vector<std::string> args_;
};

[[noreturn]] void usage_error(const std::string& message);
std::int64_t parse_id(const std::string& text, const char* what);
int parse_int(const std::string& text, const char* what);

struct Remote {
  client::ClientConfig config;
  bool json = false;
};
// Takes --server, --token, --timeout, --retries and --json (env OLIVIA_SERVER, OLIVIA_TOKEN).
Remote take_remote_flags(Args& a);

// Runs a remote command body and maps failures to the documented exit codes:
// unreachable or 503 -> 3, other 4xx -> 4, other errors -> 1, usage -> 2. With --json
// the error is also printed on stdout as {"error": {"code", "type", "message"}}.
int run_remote(const std::string& command, const std::vector<std::string>& args,
               const std::function<int(Args&, Remote&)>& body);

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
