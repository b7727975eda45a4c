// Route registration, one function per concern (each in its routes_*.cpp).
#pragma once

#include "olivia/server/app.hpp"

namespace olivia::server {

void register_plan_routes(App& app);      // plan, retrieve, embed (routes_plan.cpp)
void register_curation_routes(App& app);  // images, captions, teacher, bank (routes_curation.cpp)
void register_job_routes(App& app);       // jobs and their events (routes_jobs.cpp)
void register_admin_routes(App& app);     // models, tokens, audit (routes_models.cpp)

// {"<key>": [...], "next_cursor": last id or null}
template <class Rec>
nlohmann::json page_json(const char* key, const std::vector<Rec>& items, const store::Page& p) {
  nlohmann::json arr = nlohmann::json::array();
  for (const auto& it : items) arr.push_back(it.to_json());
  nlohmann::json next;
  if (static_cast<int>(items.size()) == p.limit && !items.empty()) next = std::to_string(items.back().id);
  return {{key, std::move(arr)}, {"next_cursor", next}};
}

}  // namespace olivia::server
