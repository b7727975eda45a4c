#include "olivia/server/app.hpp"

#include <chrono>
#include <fstream>

#include "olivia/server/log.hpp"
#include "olivia/server/routes_web.hpp"

namespace olivia::server {

namespace fs = std::filesystem;

std::shared_ptr<const ServingModel> load_serving_model(const fs::path& dir,
                                                       const std::string& version) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    throw Error(ErrorKind::kNotFound, "model directory " + dir.string() + " does not exist");
  }
  for (const char* f : {"config.json", "model.safetensors"}) {
    if (!fs::is_regular_file(dir / f, ec)) {
      throw Error(ErrorKind::kNotFound, "model directory " + dir.string() + " has no " + f);
    }
  }
  auto m = std::make_shared<ServingModel>();
  m->version = version;
  m->dir = dir;
  auto read_json = [&](const char* name, bool required) {
    std::ifstream in(dir / name);
    if (!in) {
      if (required) throw Error(ErrorKind::kNotFound, dir.string() + "/" + name + " is unreadable");
      return nlohmann::json::object();
    }
    try {
      return nlohmann::json::parse(in);
    } catch (const nlohmann::json::exception& e) {
      throw Error(ErrorKind::kCorrupt, dir.string() + "/" + name + ": " + e.what());
    }
  };
  m->config = read_json("config.json", true);
  m->card = read_json("card.json", false);
  return m;
}

App::App(ServerConfig config) : config_(std::move(config)) {
  set_log_level(config_.log_level);
  fs::create_directories(config_.data_dir);
  db_ = std::make_unique<store::Database>(fs::path(config_.data_dir) / "olivia.db");
  auth_ = std::make_unique<TokenAuth>(db_.get(), config_.tokens_file);
  if (!config_.loopback() && !auth_->enabled()) {
    throw Error(ErrorKind::kInvalidArgument,
                "refusing to listen on " + config_.host +
                    " without API tokens: pass --tokens FILE or run `oliviad token create`");
  }
  metrics_.add_gauge("olivia_model_info", "The active model version (value 1).", [this] {
    std::vector<std::pair<std::string, double>> v;
    if (auto m = model_.get()) v.emplace_back("version=\"" + m->version + "\"", 1);
    return v;
  });
  metrics_.add_gauge("olivia_ready", "1 when /readyz answers 200.", [this] {
    return std::vector<std::pair<std::string, double>>{{"", not_ready_reason().empty() ? 1.0 : 0.0}};
  });
  register_service_routes();
}

App::~App() { wait_model_load(); }

fs::path App::resolve_model_dir(std::string& version) const {
  if (!config_.model_dir.empty()) {
    version = fs::path(config_.model_dir).filename().string();
    return config_.model_dir;
  }
  auto active = db_->read([](store::Connection& c) -> std::optional<std::pair<std::string, std::string>> {
    auto st = c.prepare("SELECT version, dir FROM models WHERE active = 1");
    if (!st.step()) return std::nullopt;
    return std::make_pair(st.col_text(0), st.col_text(1));
  });
  if (active) {
    version = active->first;
    fs::path dir = active->second;
    return dir.is_absolute() ? dir : fs::path(config_.data_dir) / dir;
  }
  version = "default";
  return OLIVIA_DEFAULT_MODEL_DIR;
}

void App::start_model_load() {
  wait_model_load();
  loader_ = std::thread([this] {
    std::string version;
    try {
      auto dir = resolve_model_dir(version);
      auto t0 = std::chrono::steady_clock::now();
      model_.set(load_serving_model(dir, version));
      double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      {
        std::lock_guard lock(state_mu_);
        model_error_.clear();
      }
      log_info("model loaded", {{"version", version}, {"dir", dir.string()}, {"ms", ms}});
    } catch (const std::exception& e) {
      std::lock_guard lock(state_mu_);
      model_error_ = std::string("no model loaded: ") + e.what();
      log_warn("model not loaded", {{"reason", e.what()}});
    }
  });
}

void App::wait_model_load() {
  if (loader_.joinable()) loader_.join();
}

std::string App::not_ready_reason() const {
  if (draining_) return "draining: shutting down";
  std::lock_guard lock(state_mu_);
  if (!model_.get()) return model_error_;
  return "";
}

namespace {
bool sane_request_id(const std::string& id) {
  if (id.empty() || id.size() > 64) return false;
  for (char c : id) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.')) return false;
  }
  return true;
}
}  // namespace

Response App::handle(Request& req) {
  const auto t0 = std::chrono::steady_clock::now();
  req.request_id = req.header("x-request-id");
  if (!sane_request_id(req.request_id)) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%08llx", static_cast<unsigned long long>(++request_counter_));
    req.request_id = buf;
  }
  std::string route_name = "unmatched";
  std::string log_detail;
  Response res;
  try {
    auto m = router_.match(req.method, req.path, req.path_params);
    if (!m.route) {
      if (!m.allowed.empty()) {
        std::string allow;
        for (const auto& a : m.allowed) allow += (allow.empty() ? "" : ", ") + a;
        res = error_response(405, "method_not_allowed",
                             req.method + " is not allowed on " + req.path + " (allowed: " + allow + ")");
        res.headers.emplace_back("Allow", allow);
      } else {
        res = error_response(404, "not_found", "no route for " + req.method + " " + req.path);
      }
    } else {
      route_name = m.route->name;
      bool allowed = true;
      if (m.route->role != Role::kNone) {
        if (!auth_->enabled()) {
          req.role = Role::kAdmin;  // loopback development mode: no tokens exist
          req.actor = "local";
        } else if (auto who = auth_->authenticate(req.header("authorization"))) {
          req.role = who->role;
          req.actor = who->name;
        } else {
          allowed = false;
          res = error_response(401, "unauthorized", "missing or unknown bearer token");
          res.headers.emplace_back("WWW-Authenticate", "Bearer");
        }
        if (allowed && static_cast<int>(req.role) < static_cast<int>(m.route->role)) {
          allowed = false;
          res = error_response(403, "forbidden",
                               std::string("this route needs the ") + role_name(m.route->role) +
                                   " role; the token has " + role_name(req.role));
        }
      }
      if (allowed) res = m.route->handler(req);
    }
  } catch (...) {
    res = error_response_for_exception(std::current_exception(), &log_detail);
  }
  res.headers.emplace_back("X-Request-Id", req.request_id);
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  metrics_.observe_request(route_name, req.method, res.status, ms);
  nlohmann::json fields = {{"request_id", req.request_id}, {"method", req.method}, {"path", req.path},
                           {"route", route_name}, {"status", res.status}, {"ms", ms},
                           {"bytes_in", req.body.size()}, {"bytes_out", res.body.size()},
                           {"remote", req.remote_addr}, {"actor", req.actor}};
  if (!log_detail.empty()) fields["detail"] = log_detail;
  log(res.status >= 500 && res.status != 503 ? LogLevel::kError : LogLevel::kInfo, "request", std::move(fields));
  return res;
}

void App::register_service_routes() {
  router_.add({"GET", "/healthz", Role::kNone, "healthz", [](Request&) {
                 return Response::json({{"status", "ok"}});
               }});
  router_.add({"GET", "/readyz", Role::kNone, "readyz", [this](Request&) {
                 auto reason = not_ready_reason();
                 if (!reason.empty()) {
                   auto r = error_response(503, "overloaded", reason);
                   return r;
                 }
                 auto m = model_.get();
                 return Response::json({{"status", "ready"}, {"model_version", m->version}});
               }});
  router_.add({"GET", "/metrics", Role::kNone, "metrics", [this](Request&) {
                 return Response::text(metrics_.render(), "text/plain; version=0.0.4; charset=utf-8");
               }});
  router_.add({"GET", "/v1/openapi.json", Role::kNone, "openapi", [](Request&) {
                 return Response::text(openapi_spec(), "application/json");
               }});
  register_web_routes(*this, config_.web_dir);  // the operator console (web/)
}

}  // namespace olivia::server
