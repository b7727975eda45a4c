// Model versions: robots read them, operators activate one (the ModelService).
#include "inputs.hpp"
#include "olivia/server/model_service.hpp"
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

Response list_models(ModelService& models, Request&) {
  const auto m = models.current();
  const std::string serving = m ? m->version : "";
  auto items = models.list();
  nlohmann::json arr = nlohmann::json::array();
  for (const auto& r : items) arr.push_back(model_json(r, serving));
  return Response::json({{"models", arr}, {"next_cursor", nullptr}, {"serving", m ? nlohmann::json(serving) : nlohmann::json()}});
}

Response get_model(ModelService& models, Request& req) {
  const auto v = version_param(req);
  auto rec = models.get(v);
  if (!rec) throw HttpError(ErrorKind::kNotFound, "model version '" + v + "' does not exist");
  const auto m = models.current();
  auto j = model_json(*rec, m ? m->version : "");
  if (m && m->version == v) {
    j["bank_size"] = m->bank->size();
  }
  return Response::json(j);
}

Response activate(ModelService& models, Request& req) {
  const auto v = version_param(req);
  const auto before = models.current();
  auto m = models.activate(v, req.actor);
  // The whole model record (as GET /v1/models/{version} answers), plus what changed.
  auto rec = models.get(m->version);
  nlohmann::json j = rec ? model_json(*rec, m->version) : nlohmann::json{{"version", m->version}};
  j["active"] = true;
  j["previous"] = before ? nlohmann::json(before->version) : nlohmann::json();
  j["bank_size"] = m->bank->size();
  return Response::json(j);
}

}  // namespace

void register_model_routes(Router& router, ModelService& models) {
  ModelService* ms = &models;
  auto add = [&](const char* method, const char* path, Role role, const char* name,
                 Response (*fn)(ModelService&, Request&)) {
    router.add({method, path, role, name, [ms, fn](Request& r) { return fn(*ms, r); }});
  };
  add("GET", "/v1/models", Role::kRobot, "models_list", list_models);
  add("GET", "/v1/models/{version}", Role::kRobot, "model_get", get_model);
  add("POST", "/v1/models/{version}/activate", Role::kOperator, "model_activate", activate);
}

}  // namespace olivia::server
