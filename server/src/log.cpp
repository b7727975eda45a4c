#include "olivia/server/log.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <mutex>

namespace olivia::server {

namespace {
std::atomic<int> g_level{static_cast<int>(LogLevel::kInfo)};
std::mutex g_mu;
std::atomic<int> g_access_mode{static_cast<int>(AccessLog::Mode::kSample)};
std::atomic<int> g_access_every{100};
std::atomic<std::uint64_t> g_successes{0};

std::string now_iso8601() {
  using namespace std::chrono;
  auto now = system_clock::now();
  auto t = system_clock::to_time_t(now);
  auto ms = duration_cast<milliseconds>(now.time_since_epoch()).count() % 1000;
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[64];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900,
                tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, static_cast<int>(ms));
  return buf;
}
}  // namespace

void set_log_level(LogLevel level) { g_level = static_cast<int>(level); }
bool log_enabled(LogLevel level) { return static_cast<int>(level) >= g_level.load(); }

std::uint64_t access_log_weight(const AccessLog& policy, int status, std::uint64_t nth_success) {
  if (status >= 400 || policy.mode == AccessLog::Mode::kAll) return 1;
  if (policy.mode == AccessLog::Mode::kErrors) return 0;
  const auto every = static_cast<std::uint64_t>(std::max(policy.every, 1));
  return nth_success % every == 0 ? every : 0;
}

void set_access_log(AccessLog policy) {
  g_access_mode = static_cast<int>(policy.mode);
  g_access_every = policy.every;
}

std::uint64_t access_log_weight(int status) {
  const AccessLog policy{static_cast<AccessLog::Mode>(g_access_mode.load()), g_access_every.load()};
  // Only successes under sample:N take a number: the count is the sampling's clock.
  const bool counted = status < 400 && policy.mode == AccessLog::Mode::kSample;
  return access_log_weight(policy, status, counted ? g_successes.fetch_add(1) : 0);
}

void log(LogLevel level, const std::string& msg, nlohmann::json fields) {
  if (!log_enabled(level)) return;
  nlohmann::json line = {{"ts", now_iso8601()}, {"level", log_level_name(level)}, {"msg", msg}};
  if (fields.is_object()) {
    for (auto& [k, v] : fields.items()) line[k] = std::move(v);
  }
  std::string s = line.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  std::lock_guard lock(g_mu);
  std::fprintf(stderr, "%s\n", s.c_str());
  std::fflush(stderr);
}

}  // namespace olivia::server
