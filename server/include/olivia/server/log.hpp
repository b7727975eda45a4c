// One JSON object per line on stderr: {"ts", "level", "msg", ...fields}.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>

#include "olivia/server/config.hpp"

namespace olivia::server {

void set_log_level(LogLevel level);
bool log_enabled(LogLevel level);

// The access log (--access-log): whether the "request" line of an answer with `status`
// is written, as the number of requests that line stands for: 0 (not written), 1 (every
// error, every request under `all`), N (a successful request under sample:N).
// `nth_success` counts successful requests from 0; the first of every N is written.
std::uint64_t access_log_weight(const AccessLog& policy, int status, std::uint64_t nth_success);
// The same with the process's policy (set_access_log) and its count of successes.
void set_access_log(AccessLog policy);
std::uint64_t access_log_weight(int status);

void log(LogLevel level, const std::string& msg, nlohmann::json fields = nlohmann::json::object());
inline void log_info(const std::string& m, nlohmann::json f = nlohmann::json::object()) {
  log(LogLevel::kInfo, m, std::move(f));
}
inline void log_warn(const std::string& m, nlohmann::json f = nlohmann::json::object()) {
  log(LogLevel::kWarn, m, std::move(f));
}
inline void log_error(const std::string& m, nlohmann::json f = nlohmann::json::object()) {
  log(LogLevel::kError, m, std::move(f));
}

}  // namespace olivia::server
