// Route registration, one function per concern (each in its routes_*.cpp). Each gets
// the one service its handlers call, and the config for its limits; none sees the App.
#pragma once

#include <atomic>
#include <memory>

#include "olivia/server/auth.hpp"
#include "olivia/server/config.hpp"
#include "olivia/server/curation_service.hpp"
#include "olivia/server/http_types.hpp"
#include "olivia/server/job_service.hpp"
#include "olivia/server/metrics.hpp"
#include "olivia/server/model_service.hpp"
#include "olivia/server/plan_service.hpp"
#include "olivia/store/records.hpp"

namespace olivia::server {

// plan, retrieve, embed (routes_plan.cpp); stage timings into `metrics`
void register_plan_routes(Router& router, PlanService& plans, const ServerConfig& config, Metrics& metrics);
// images, captions, the teacher, the bank (routes_curation.cpp); `auth` says whether
// callers have identities (a caption's "operator:NAME" must then be the caller)
void register_curation_routes(Router& router, CurationService& curation, const ServerConfig& config,
                              const TokenAuth& auth);
// jobs and their events (routes_jobs.cpp); streams end when `draining` is set
void register_job_routes(Router& router, JobService& jobs, const ServerConfig& config,
                         const std::atomic<bool>& draining);
// model versions: list, get, activate (routes_models.cpp)
void register_model_routes(Router& router, ModelService& models);
// tokens, the audit log, whoami (routes_admin.cpp)
void register_admin_routes(Router& router, TokenAuth& auth, store::Database& db, const ServerConfig& config);

// Adds `fn(ctx, request)` as a route. The routes of one concern share one context
// (the service they call, the config's limits), kept alive by the handlers the router
// holds.
template <class Ctx>
void add_route(Router& router, const std::shared_ptr<Ctx>& ctx, const char* method, const char* path, Role role,
               const char* name, Response (*fn)(Ctx&, Request&)) {
  router.add({method, path, role, name, [ctx, fn](Request& q) { return fn(*ctx, q); }});
}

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
