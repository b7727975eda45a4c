// Route registration, one function per concern (each in its routes_*.cpp).
#pragma once

#include "olivia/server/app.hpp"

namespace olivia::server {

void register_plan_routes(App& app);      // plan, retrieve, embed (routes_plan.cpp)
void register_curation_routes(App& app);  // images, captions, teacher, bank (routes_curation.cpp)
void register_job_routes(App& app);       // jobs and their events (routes_jobs.cpp)
void register_admin_routes(App& app);     // models, tokens, audit (routes_models.cpp)

// Lists ask the store for one row more than the page holds: that row only says that
// another page follows (so a page that is exactly full, with nothing after it, gets no
// cursor).
inline store::Page one_more(store::Page p) {
  ++p.limit;
  return p;
}

// Trims rows fetched with one_more(p) to the page; answers the page's last id as the
// next cursor while rows follow, else null.
template <class Rec>
nlohmann::json trim_page(std::vector<Rec>& items, const store::Page& p) {
  if (static_cast<int>(items.size()) <= p.limit || p.limit <= 0) return nullptr;
  items.erase(items.begin() + p.limit, items.end());
  return std::to_string(items.back().id);
}

// {"<key>": [...], "next_cursor": ...}, from rows fetched with one_more(p).
template <class Rec>
nlohmann::json page_json(const char* key, std::vector<Rec> items, const store::Page& p) {
  nlohmann::json next = trim_page(items, p);
  nlohmann::json arr = nlohmann::json::array();
  for (const auto& it : items) arr.push_back(it.to_json());
  return {{key, std::move(arr)}, {"next_cursor", next}};
}

}  // namespace olivia::server
