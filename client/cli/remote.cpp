#include "remote.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <iterator>
#include <sstream>

#include "command.hpp"

namespace olivia::cli {

const char* const kRemoteFooter =
    "global flags, before or after the command (olivia --help):\n"
    "  --server URL (env OLIVIA_SERVER), --token T (env OLIVIA_TOKEN) or --token-file F,\n"
    "  --timeout S, --retries N\n"
    "exit codes: 0 ok, 1 failed, 2 usage, 3 unreachable or not ready, 4 rejected (4xx)";

GlobalOptions& global_options() {
  static GlobalOptions g;
  return g;
}

void add_global_options(CLI::App& root) {
  GlobalOptions& g = global_options();
  const std::string group = "global flags (remote commands; before or after the command)";
  root.add_option("--server", g.server, "oliviad to talk to")
      ->envname("OLIVIA_SERVER")
      ->type_name("URL")
      ->group(group);
  root.add_option("--token", g.token, "bearer token")->envname("OLIVIA_TOKEN")->type_name("T")->group(group);
  root.add_option("--token-file", g.token_file,
                  "read the bearer token from file F (its first line; wins over --token and OLIVIA_TOKEN)")
      ->check(existing_file())
      ->type_name("F")
      ->group(group);
  root.add_option("--timeout", g.timeout, "seconds to wait for an answer")
      ->check(CLI::Range(1, 86400))
      ->type_name("S")
      ->group(group);
  root.add_option("--retries", g.retries, "retries on 429/503 and connection failures")
      ->check(CLI::Range(0, 100))
      ->type_name("N")
      ->group(group);
}

std::string global_token() {
  const GlobalOptions& g = global_options();
  if (g.token_file.empty()) return g.token;
  std::ifstream in(g.token_file);
  std::string token;
  if (!in || !std::getline(in, token)) usage_error("--token-file " + g.token_file + ": cannot read a token");
  while (!token.empty() && (token.back() == '\r' || token.back() == ' ' || token.back() == '\t')) token.pop_back();
  if (token.empty()) usage_error("--token-file " + g.token_file + ": the first line is empty");
  return token;
}

void add_json_flag(CLI::App* sub, bool& json) {
  sub->add_flag("--json", json, "machine-readable output on stdout");
}

int run_remote(const std::string& command, bool json, const std::function<int(Remote&)>& body) {
  Remote remote;
  const GlobalOptions& g = global_options();
  remote.config.server = g.server;
  remote.config.token = global_token();  // a usage error propagates to main (exit 2)
  remote.config.read_timeout = std::chrono::seconds(g.timeout);
  remote.config.max_retries = g.retries;
  remote.json = json;
  auto report = [&](int code, const std::string& type, const std::string& message) {
    std::fprintf(stderr, "olivia %s: %s%s%s\n", command.c_str(), message.c_str(),
                 type.empty() ? "" : " (", type.empty() ? "" : (type + ")").c_str());
    if (remote.json) {
      std::cout << nlohmann::json{{"error", {{"code", code}, {"type", type}, {"message", message}}}}.dump()
                << std::endl;
    }
  };
  try {
    return body(remote);
  } catch (const client::UnreachableError& e) {
    report(0, e.type(), e.what());
    return kExitUnavailable;
  } catch (const client::ClientError& e) {
    report(e.status(), e.type(), e.what());
    if (e.status() == 503) return kExitUnavailable;
    if (e.status() >= 400 && e.status() < 500) return kExitRejected;
    return kExitFailure;
  } catch (const Error& e) {
    if (e.kind() == ErrorKind::kInvalidArgument) throw;  // a usage error: main prints it, exit 2
    report(1, error_kind_name(e.kind()), e.what());
    return kExitFailure;
  }
}

void print_json(const nlohmann::json& j) { std::cout << j.dump(2) << std::endl; }

void print_table(const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows) {
  std::vector<std::size_t> w(header.size());
  for (std::size_t i = 0; i < header.size(); ++i) w[i] = header[i].size();
  for (const auto& r : rows)
    for (std::size_t i = 0; i < r.size() && i < w.size(); ++i) w[i] = std::max(w[i], r[i].size());
  auto line = [&](const std::vector<std::string>& cells) {
    std::string out;
    for (std::size_t i = 0; i < w.size(); ++i) {
      std::string c = i < cells.size() ? cells[i] : "";
      out += c;
      if (i + 1 < w.size()) out += std::string(w[i] - c.size() + 2, ' ');
    }
    while (!out.empty() && out.back() == ' ') out.pop_back();
    std::cout << out << '\n';
  };
  line(header);
  for (const auto& r : rows) line(r);
  std::cout.flush();
}

std::string shorten(const std::string& s, std::size_t max) {
  std::string one = s;
  std::replace(one.begin(), one.end(), '\n', ' ');
  if (one.size() <= max) return one;
  return one.substr(0, max > 3 ? max - 3 : max) + "...";
}

std::string fixed(double v, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

std::string progress_bar(double fraction, int width) {
  fraction = std::clamp(fraction, 0.0, 1.0);
  int filled = static_cast<int>(fraction * width + 0.5);
  char pct[16];
  std::snprintf(pct, sizeof pct, "%4d%%", static_cast<int>(fraction * 100 + 0.5));
  std::string out;
  out.reserve(static_cast<std::size_t>(width) + 8);
  out.push_back('[');
  out.append(static_cast<std::size_t>(filled), '#');
  out.append(static_cast<std::size_t>(width - filled), '.');
  out.append("] ");
  out.append(pct);
  return out;
}

std::string read_input(const std::string& path) {
  if (path == "-") {
    std::ostringstream os;
    os << std::cin.rdbuf();
    return os.str();
  }
  return client::read_file_bytes(path);
}

void write_output(const std::string& path, const std::string& bytes) {
  if (path.empty() || path == "-") {
    std::cout << bytes;
    std::cout.flush();
    return;
  }
  std::ofstream out(path, std::ios::binary);
  out << bytes;
  if (!out) throw Error(ErrorKind::kIo, path + ": cannot write");
}

}  // namespace olivia::cli
