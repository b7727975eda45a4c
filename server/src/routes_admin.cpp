// API tokens (admin), the audit log (operator), and who the caller is (any
// authenticated caller): what TokenAuth knows, and the store's audit table.
#include "inputs.hpp"
#include "olivia/server/auth.hpp"
#include "olivia/store/audit.hpp"
#include "olivia/store/tokens.hpp"
#include "routes.hpp"

namespace olivia::server {

namespace {

struct AdminRoutes {
  TokenAuth& auth;
  store::Database& db;  // tokens are created in it; the audit log is read from it
  const ServerConfig& config;
};

Response list_tokens(AdminRoutes& r, Request&) {
  nlohmann::json arr = nlohmann::json::array();
  for (const auto& t : r.db.read([](store::Reader& c) { return store::list_tokens(c, false); })) {
    arr.push_back({{"id", t.id}, {"name", t.name}, {"role", t.role}, {"created_at", t.created_at},
                   {"revoked_at", t.revoked_at ? nlohmann::json(*t.revoked_at) : nlohmann::json()}});
  }
  return Response::json({{"tokens", arr}, {"next_cursor", nullptr}});
}

Response create_token(AdminRoutes& r, Request& req) {
  const auto j = json_body(req);
  const auto role_s = str_field(j, "role", "role", true, 16);
  const auto role = role_from_name(role_s);
  if (!role) bad_request("role: expected robot, operator or admin");
  const auto name = str_field(j, "name", "name", true, 64);
  const auto token = TokenAuth::create(r.db, *role, name, req.actor, "api");
  r.auth.reload();
  nlohmann::json out = {{"name", name}, {"role", role_s}, {"token", token},
                        {"note", "shown once; only its sha256 is stored"}};
  if (!r.auth.enabled()) {
    out["note"] = "shown once; only its sha256 is stored. This daemon started without tokens and stays open "
                  "(loopback development) until it restarts; from then on tokens are required";
  }
  return Response::json(out, 201);
}

Response revoke_token(AdminRoutes& r, Request& req) {
  const auto& name = req.path_params.at("name");
  r.auth.revoke_via_api(name, req.actor);
  return Response::json({{"revoked", name}});
}

// The caller's role and token name, as App::handle resolved them: a client (the console)
// asks instead of guessing from a 403's wording. Without tokens (loopback development) the
// implicit role every caller gets, and no token name.
Response who_am_i(AdminRoutes& r, Request& req) {
  const bool tokens = r.auth.enabled();
  return Response::json({{"role", role_name(req.role)},
                         {"token", tokens ? nlohmann::json(req.actor) : nlohmann::json()},
                         {"auth", tokens ? "tokens" : "none"}});
}

Response list_audit(AdminRoutes& r, Request& req) {
  const auto p = page_from(req, r.config.max_list_limit);
  auto items = r.db.read([&](store::Reader& c) { return store::list_audit(c, one_more(p)); });
  const nlohmann::json next = trim_page(items, p);
  nlohmann::json arr = nlohmann::json::array();
  for (const auto& e : items) {
    arr.push_back({{"id", e.id}, {"at", e.at}, {"actor", e.actor}, {"action", e.action}, {"subject", e.subject},
                   {"detail", e.detail}});
  }
  return Response::json({{"entries", arr}, {"next_cursor", next}});
}

}  // namespace

void register_admin_routes(Router& router, TokenAuth& auth, store::Database& db, const ServerConfig& config) {
  const auto r = std::make_shared<AdminRoutes>(AdminRoutes{auth, db, config});
  add_route(router, r, "GET", "/v1/tokens", Role::kAdmin, "tokens_list", list_tokens);
  add_route(router, r, "POST", "/v1/tokens", Role::kAdmin, "tokens_create", create_token);
  add_route(router, r, "DELETE", "/v1/tokens/{name}", Role::kAdmin, "token_revoke", revoke_token);
  add_route(router, r, "GET", "/v1/audit", Role::kOperator, "audit_list", list_audit);
  add_route(router, r, "GET", "/v1/whoami", Role::kRobot, "whoami", who_am_i);
}

}  // namespace olivia::server
