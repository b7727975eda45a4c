// One JSON object per line on stderr: {"ts", "level", "msg", ...fields}.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "olivia/server/config.hpp"

namespace olivia::server {

void set_log_level(LogLevel level);
bool log_enabled(LogLevel level);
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
