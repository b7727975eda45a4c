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

const char* const kRemoteFlagsHelp =
    "common flags:\n"
    "  --server URL    oliviad to talk to (env OLIVIA_SERVER, default http://127.0.0.1:8080)\n"
    "  --token T       bearer token (env OLIVIA_TOKEN)\n"
    "  --timeout S     seconds to wait for an answer (default 30)\n"
    "  --retries N     retries on 429/503 and connection failures (default 3)\n"
    "  --json          machine-readable output on stdout\n"
    "exit codes: 0 ok, 1 failed, 2 usage, 3 unreachable or not ready, 4 rejected (4xx)";

void usage_error(const std::string& message) { throw Error(ErrorKind::kInvalidArgument, message); }

bool Args::flag(const std::string& name) {
  auto it = std::find(args_.begin(), args_.end(), name);
  if (it == args_.end()) return false;
  args_.erase(it);
  return true;
}

std::optional<std::string> Args::value(const std::string& name) {
  for (auto it = args_.begin(); it != args_.end(); ++it) {
    if (*it == name) {
      if (std::next(it) == args_.end()) usage_error(name + " needs a value");
      std::string v = *std::next(it);
      args_.erase(it, it + 2);
      return v;
    }
    if (it->rfind(name + "=", 0) == 0) {
      std::string v = it->substr(name.size() + 1);
      args_.erase(it);
      return v;
    }
  }
  return std::nullopt;
}

std::vector<std::string> Args::values(const std::string& name) {
  std::vector<std::string> out;
  while (auto v = value(name)) out.push_back(*v);
  return out;
}

std::vector<std::string> Args::positional() {
  for (const auto& a : args_) {
    if (a.size() > 1 && a[0] == '-' && a != "-") usage_error("unknown option " + a);
  }
  return args_;
}

std::int64_t parse_id(const std::string& text, const char* what) {
  try {
    std::size_t used = 0;
    long long v = std::stoll(text, &used);
    if (used == text.size() && v > 0) return v;
  } catch (const std::exception&) {
  }
  usage_error(std::string(what) + ": '" + text + "' is not a positive id");
}

int parse_int(const std::string& text, const char* what) {
  try {
    std::size_t used = 0;
    int v = std::stoi(text, &used);
    if (used == text.size() && v >= 0) return v;
  } catch (const std::exception&) {
  }
  usage_error(std::string(what) + ": '" + text + "' is not a number");
}

Remote take_remote_flags(Args& a) {
  Remote r;
  if (const char* s = std::getenv("OLIVIA_SERVER"); s && *s) r.config.server = s;
  if (const char* t = std::getenv("OLIVIA_TOKEN"); t && *t) r.config.token = t;
  if (auto s = a.value("--server")) r.config.server = *s;
  if (auto t = a.value("--token")) r.config.token = *t;
  if (auto t = a.value("--timeout")) r.config.read_timeout = std::chrono::seconds(parse_int(*t, "--timeout"));
  if (auto n = a.value("--retries")) r.config.max_retries = parse_int(*n, "--retries");
  r.json = a.flag("--json");
  return r;
}

int run_remote(const std::string& command, const std::vector<std::string>& args,
               const std::function<int(Args&, Remote&)>& body) {
  Args a(args);
  Remote remote = take_remote_flags(a);  // usage errors propagate to main (exit 2)
  auto report = [&](int code, const std::string& type, const std::string& message) {
    std::fprintf(stderr, "olivia %s: %s%s%s\n", command.c_str(), message.c_str(),
                 type.empty() ? "" : " (", type.empty() ? "" : (type + ")").c_str());
    if (remote.json) {
      std::cout << nlohmann::json{{"error", {{"code", code}, {"type", type}, {"message", message}}}}.dump()
                << std::endl;
    }
  };
  try {
    return body(a, remote);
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
