// Table `audit_log`: who changed what, in the transaction that changed it.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "olivia/store/database.hpp"

namespace olivia::store {

void audit(Writer& w, const std::string& actor, const std::string& action,
           const std::string& subject, const nlohmann::json& detail = nlohmann::json::object());
struct AuditEntry {
  std::int64_t id;
  std::string at, actor, action, subject;
  nlohmann::json detail;
};
std::vector<AuditEntry> list_audit(Reader& r, const Page& p);
// The id of the newest row (0 when the log is empty).
std::int64_t last_audit_id(Reader& r);

}  // namespace olivia::store
