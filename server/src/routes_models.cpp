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

struct ModelRoutes {
  ModelService& models;
};

nlohmann::json model_json(const store::ModelRecord& m, const std::string& serving) {
  auto j = m.to_json();
  j["serving"] = m.version == serving;
  return j;
}

Response list_models(ModelRoutes& r, Request&) {
  const auto m = r.models.current();
  const std::string serving = m ? m->version : "";
  auto items = r.models.list();
  nlohmann::json arr = nlohmann::json::array();
  for (const auto& r : items) arr.push_back(model_json(r, serving));
  return Response::json({{"models", arr}, {"next_cursor", nullptr}, {"serving", m ? nlohmann::json(serving) : nlohmann::json()}});
}

Response get_model(ModelRoutes& r, Request& req) {
  const auto v = version_param(req);
  auto rec = r.models.get(v);
  if (!rec) throw HttpError(ErrorKind::kNotFound, "model version '" + v + "' does not exist");
  const auto m = r.models.current();
  auto j = model_json(*rec, m ? m->version : "");
  if (m && m->version == v) {
    j["bank_size"] = m->bank->size();
  }
  return Response::json(j);
}

Response activate(ModelRoutes& r, Request& req) {
  const auto v = version_param(req);
  const auto before = r.models.current();
  auto m = r.models.activate(v, req.actor);
  // The whole model record (as GET /v1/models/{version} answers), plus what changed.
  auto rec = r.models.get(m->version);
  nlohmann::json j = rec ? model_json(*rec, m->version) : nlohmann::json{{"version", m->version}};
  j["active"] = true;
  j["previous"] = before ? nlohmann::json(before->version) : nlohmann::json();
  j["bank_size"] = m->bank->size();
  return Response::json(j);
}

}  // namespace

void register_model_routes(Router& router, ModelService& models) {
  const auto r = std::make_shared<ModelRoutes>(ModelRoutes{models});
  add_route(router, r, "GET", "/v1/models", Role::kRobot, "models_list", list_models);
  add_route(router, r, "GET", "/v1/models/{version}", Role::kRobot, "model_get", get_model);
  add_route(router, r, "POST", "/v1/models/{version}/activate", Role::kOperator, "model_activate", activate);
}

}  // namespace olivia::server
