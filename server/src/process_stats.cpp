#include "olivia/server/process_stats.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

namespace olivia::server {

namespace {

std::string read_text(const char* path) {
  std::ifstream in(path);
  std::ostringstream os;
  os << in.rdbuf();
  return in ? os.str() : std::string();
}

}  // namespace

bool parse_proc_stat(const std::string& stat, double ticks_per_second, double page_bytes, double boot_time,
                     ProcessStats& out) {
  // "pid (comm) state ppid ...": the name ends at the last ')'; fields from the state on
  // are space-separated numbers (proc(5) numbers them from 1: state is field 3).
  const auto close = stat.rfind(')');
  if (close == std::string::npos || ticks_per_second <= 0) return false;
  std::istringstream rest(stat.substr(close + 1));
  std::vector<std::string> f;  // f[0] is field 3
  for (std::string tok; rest >> tok;) f.push_back(tok);
  if (f.size() < 22) return false;
  auto field = [&](int n) { return std::strtod(f[static_cast<std::size_t>(n - 3)].c_str(), nullptr); };
  const double utime = field(14), stime = field(15), starttime = field(22), vsize = field(23), rss = field(24);
  out.cpu_seconds = (utime + stime) / ticks_per_second;
  out.start_time_seconds = boot_time + starttime / ticks_per_second;
  out.virtual_bytes = vsize;
  out.resident_bytes = rss * page_bytes;
  return true;
}

std::optional<double> parse_boot_time(const std::string& proc_stat) {
  std::istringstream in(proc_stat);
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("btime ", 0) == 0) return std::strtod(line.c_str() + 6, nullptr);
  }
  return std::nullopt;
}

std::optional<ProcessStats> read_process_stats() {
  static const double ticks = static_cast<double>(::sysconf(_SC_CLK_TCK));
  static const double page = static_cast<double>(::sysconf(_SC_PAGESIZE));
  static const double boot = parse_boot_time(read_text("/proc/stat")).value_or(0.0);
  ProcessStats s;
  if (!parse_proc_stat(read_text("/proc/self/stat"), ticks, page, boot, s)) return std::nullopt;
  std::error_code ec;
  for (auto it = std::filesystem::directory_iterator("/proc/self/fd", ec);
       !ec && it != std::filesystem::directory_iterator(); it.increment(ec)) {
    ++s.open_fds;
  }
  if (s.open_fds > 0) --s.open_fds;  // the iterator's own descriptor of /proc/self/fd
  rlimit lim{};
  if (::getrlimit(RLIMIT_NOFILE, &lim) == 0 && lim.rlim_cur != RLIM_INFINITY) {
    s.max_fds = static_cast<int>(std::min<rlim_t>(lim.rlim_cur, 1 << 30));
  }
  return s;
}

}  // namespace olivia::server
