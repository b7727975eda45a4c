// The daemon process's own resources, read from /proc/self for the standard
// process_* series of /metrics (the names every Prometheus client library exports).
#pragma once

#include <optional>
#include <string>

namespace olivia::server {

struct ProcessStats {
  double cpu_seconds = 0;         // user + system CPU time
  double resident_bytes = 0;      // resident set size
  double virtual_bytes = 0;       // virtual memory size
  double start_time_seconds = 0;  // since the Unix epoch
  int open_fds = 0;
  int max_fds = 0;                // the soft RLIMIT_NOFILE; 0 when unlimited or unknown
};

// Fills cpu_seconds, virtual_bytes, resident_bytes and start_time_seconds from the text
// of /proc/<pid>/stat (the process name in it may hold spaces and parentheses), given
// the clock ticks per second, the page size and the boot time (btime of /proc/stat, s
// since the epoch). False when the text is not a stat line.
bool parse_proc_stat(const std::string& stat, double ticks_per_second, double page_bytes, double boot_time,
                     ProcessStats& out);
// The btime line of /proc/stat's text (seconds since the epoch), or nullopt.
std::optional<double> parse_boot_time(const std::string& proc_stat);

// This process now; nullopt when /proc is not readable.
std::optional<ProcessStats> read_process_stats();

}  // namespace olivia::server
