// Model versions (robot reads, operator activates), API tokens (admin), audit log, and
// who the caller is (any authenticated caller).
#include "inputs.hpp"
#include "routes.hpp"

namespace olivia::server {

namespace {

std::string version_param(const Request& req) {
  const auto& v = req.path_params.at("version");
  bool ok = !v.empty() && v.size() <= 64 && v[0] != '.';
  for (char ch : v) ok = ok && (std::isalnum(static_cast<unsigned char>(ch)) || ch == '-' || ch == '_' || ch == '.');
  if (!ok) throw HttpError(ErrorKind::kNotFound, "version: '" + v.substr(0, 64) + "' is not a model version");
  return v;
}

nlohmann::json model_json(const store::ModelRecord& m, const std::string& serving) {
  auto j = m.to_json();
  j["serving"] = m.version == serving;
  return j;
}

Response list_models(App& app, Request&) {
  const auto m = app.model().get();
  const std::string serving = m ? m->version : "";
  auto items = app.db().read([](store::Reader& c) { return store::list_models(c); });
  nlohmann::json arr = nlohmann::json::array();
  for (const auto& r : items) arr.push_back(model_json(r, serving));
  return Response::json({{"models", arr}, {"next_cursor", nullptr}, {"serving", m ? nlohmann::json(serving) : nlohmann::json()}});
}

Response get_model(App& app, Request& req) {
  const auto v = version_param(req);
  auto rec = app.db().read([&](store::Reader& c) { return store::get_model(c, v); });
  if (!rec) throw HttpError(ErrorKind::kNotFound, "model version '" + v + "' does not exist");
  const auto m = app.model().get();
  auto j = model_json(*rec, m ? m->version : "");
  if (m && m->version == v) {
    j["bank_size"] = m->bank->size();
  }
  return Response::json(j);
}

Response activate(App& app, Request& req) {
  const auto v = version_param(req);
  const auto before = app.model().get();
  auto m = app.activate_version(v, req.actor);
  // The whole model record (as GET /v1/models/{version} answers), plus what changed.
  auto rec = app.db().read([&](store::Reader& c) { return store::get_model(c, m->version); });
  nlohmann::json j = rec ? model_json(*rec, m->version) : nlohmann::json{{"version", m->version}};
  j["active"] = true;
  j["previous"] = before ? nlohmann::json(before->version) : nlohmann::json();
  j["bank_size"] = m->bank->size();
  return Response::json(j);
}

Response list_tokens(App& app, Request&) {
  nlohmann::json arr = nlohmann::json::array();
  for (const auto& t : app.db().read([](store::Reader& c) { return store::list_tokens(c, false); })) {
    arr.push_back({{"id", t.id}, {"name", t.name}, {"role", t.role}, {"created_at", t.created_at},
                   {"revoked_at", t.revoked_at ? nlohmann::json(*t.revoked_at) : nlohmann::json()}});
  }
  return Response::json({{"tokens", arr}, {"next_cursor", nullptr}});
}

Response create_token(App& app, Request& req) {
  const auto j = json_body(req);
  const auto role_s = str_field(j, "role", "role", true, 16);
  const auto role = role_from_name(role_s);
  if (!role) bad_request("role: expected robot, operator or admin");
  const auto name = str_field(j, "name", "name", true, 64);
  const auto token = TokenAuth::create(app.db(), *role, name, req.actor, "api");
  app.auth().reload();
  nlohmann::json out = {{"name", name}, {"role", role_s}, {"token", token},
                        {"note", "shown once; only its sha256 is stored"}};
  if (!app.auth().enabled()) {
    out["note"] = "shown once; only its sha256 is stored. This daemon started without tokens and stays open "
                  "(loopback development) until it restarts; from then on tokens are required";
  }
  return Response::json(out, 201);
}

Response revoke_token(App& app, Request& req) {
  const auto& name = req.path_params.at("name");
  app.auth().revoke_via_api(name, req.actor);
  return Response::json({{"revoked", name}});
}

// The caller's role and token name, as App::handle resolved them: a client (the console)
// asks instead of guessing from a 403's wording. Without tokens (loopback development) the
// implicit role every caller gets, and no token name.
Response who_am_i(App& app, Request& req) {
  const bool tokens = app.auth().enabled();
  return Response::json({{"role", role_name(req.role)},
                         {"token", tokens ? nlohmann::json(req.actor) : nlohmann::json()},
                         {"auth", tokens ? "tokens" : "none"}});
}

Response list_audit(App& app, Request& req) {
  const auto p = page_from(req, app.config().max_list_limit);
  auto items = app.db().read([&](store::Reader& c) { return store::list_audit(c, one_more(p)); });
  const nlohmann::json next = trim_page(items, p);
  nlohmann::json arr = nlohmann::json::array();
  for (const auto& e : items) {
    arr.push_back({{"id", e.id}, {"at", e.at}, {"actor", e.actor}, {"action", e.action}, {"subject", e.subject},
                   {"detail", e.detail}});
  }
  return Response::json({{"entries", arr}, {"next_cursor", next}});
}

}  // namespace

void register_admin_routes(App& app) {
  App* a = &app;
  auto add = [&](const char* method, const char* path, Role role, const char* name, Response (*fn)(App&, Request&)) {
    app.add_route({method, path, role, name, [a, fn](Request& r) { return fn(*a, r); }});
  };
  add("GET", "/v1/models", Role::kRobot, "models_list", list_models);
  add("GET", "/v1/models/{version}", Role::kRobot, "model_get", get_model);
  add("POST", "/v1/models/{version}/activate", Role::kOperator, "model_activate", activate);
  add("GET", "/v1/tokens", Role::kAdmin, "tokens_list", list_tokens);
  add("POST", "/v1/tokens", Role::kAdmin, "tokens_create", create_token);
  add("DELETE", "/v1/tokens/{name}", Role::kAdmin, "token_revoke", revoke_token);
  add("GET", "/v1/audit", Role::kOperator, "audit_list", list_audit);
  add("GET", "/v1/whoami", Role::kRobot, "whoami", who_am_i);
}

void App::register_feature_routes() {
  register_plan_routes(*this);
  register_curation_routes(*this);
  register_job_routes(*this);
  register_admin_routes(*this);
}

}  // namespace olivia::server
