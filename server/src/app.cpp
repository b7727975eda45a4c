#include "olivia/server/app.hpp"

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <random>
#include <set>

#include "olivia/model/tensor.hpp"
#include "olivia/server/idempotency.hpp"
#include "olivia/server/log.hpp"
#include "olivia/server/origin_guard.hpp"
#include "olivia/server/process_stats.hpp"
#include "olivia/server/routes_web.hpp"
#include "routes.hpp"
#include "olivia/version.hpp"

namespace olivia::server {

namespace fs = std::filesystem;

namespace {

// 16 hex digits drawn at start-up: request ids ("<prefix>-<counter>") of two runs of the
// daemon, or of two daemons behind one proxy, never collide (the counter alone restarted at 1).
std::string random_request_id_prefix() {
  std::random_device rd;
  const std::uint64_t r = (static_cast<std::uint64_t>(rd()) << 32) ^ rd();
  char buf[24];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(r));
  return buf;
}

// The standard process_* series (as the Prometheus client libraries name them).
void add_process_metrics(Metrics& m) {
  using Series = std::vector<std::pair<std::string, double>>;
  auto one = [](double ProcessStats::*field) {
    return [field] {
      const auto s = read_process_stats();
      return s ? Series{{"", (*s).*field}} : Series{};
    };
  };
  m.add_counter("process_cpu_seconds_total", "User and system CPU time spent, in seconds.", one(&ProcessStats::cpu_seconds));
  m.add_gauge("process_resident_memory_bytes", "Resident memory size in bytes.", one(&ProcessStats::resident_bytes));
  m.add_gauge("process_virtual_memory_bytes", "Virtual memory size in bytes.", one(&ProcessStats::virtual_bytes));
  m.add_gauge("process_start_time_seconds", "Start time of the process since the Unix epoch, in seconds.",
              one(&ProcessStats::start_time_seconds));
  m.add_gauge("process_open_fds", "Open file descriptors.", [] {
    const auto s = read_process_stats();
    return s ? Series{{"", static_cast<double>(s->open_fds)}} : Series{};
  });
  m.add_gauge("process_max_fds", "The limit of open file descriptors.", [] {
    const auto s = read_process_stats();
    return s && s->max_fds > 0 ? Series{{"", static_cast<double>(s->max_fds)}} : Series{};
  });
}

}  // namespace

App::App(ServerConfig config) : config_(std::move(config)), request_id_prefix_(random_request_id_prefix()) {
  set_log_level(config_.log_level);
  set_access_log(config_.access_log);
  // Plans run concurrently on the HTTP workers, one request per core: a matrix product
  // that fanned out to an OpenMP team per request would oversubscribe the cores and spin.
  model::set_num_threads(1);
  fs::create_directories(config_.data_dir);
  data_lock_ = std::make_unique<store::DataDirLock>(config_.data_dir);
  db_ = std::make_unique<store::Database>(fs::path(config_.data_dir) / "olivia.db");
  auth_ = std::make_unique<TokenAuth>(db_.get(), config_.tokens_file);
  if (!config_.loopback() && !auth_->enabled()) {
    throw Error(ErrorKind::kInvalidArgument,
                "refusing to listen on " + config_.host +
                    " without API tokens: pass --tokens FILE or run `oliviad token create`");
  }
  blobs_ = std::make_unique<store::BlobStore>(fs::path(config_.data_dir) / "blobs");
  if (!config_.teacher_url.empty()) {
    TeacherConfig tc;
    tc.url = config_.teacher_url;
    tc.model = config_.teacher_model;
    tc.prompt = config_.teacher_prompt;
    if (const char* key = std::getenv(config_.teacher_key_env.c_str())) tc.api_key = key;
    teacher_ = std::make_unique<Teacher>(tc);
    teacher_job_ = std::make_unique<TeacherJob>(*teacher_, *db_, *blobs_,
                                                [this](std::int64_t id) { curation_->captions_changed({id}); });
  }
  // The services, each over what it needs (no service sees the App).
  models_ = std::make_unique<ModelService>(config_, *db_);
  jobs_ = std::make_unique<JobService>(config_, *db_, *blobs_, *models_, teacher_job_.get());
  curation_ = std::make_unique<CurationService>(config_, *db_, *blobs_, *models_, *jobs_);
  plans_ = std::make_unique<PlanService>(config_, *db_, *blobs_, *models_);
  forget_unfinished_idempotent_requests(*db_);
  add_metrics();
  register_service_routes();
  register_plan_routes(router_, *plans_, config_, metrics_);
  register_curation_routes(router_, *curation_, config_, *auth_);
  register_job_routes(router_, *jobs_, config_, draining_);
  register_model_routes(router_, *models_);
  register_admin_routes(router_, *auth_, *db_, config_);
  register_web_routes(router_, config_.web_dir);  // the operator console (web/)
}

void App::add_metrics() {
  auto& plan_gate = plans_->gate();
  auto& buffer = plans_->buffer();
  metrics_.add_gauge("olivia_plan_queue_requests",
                     "Requests (plan, retrieve, embed) computing in a plan slot or waiting for one.", [&plan_gate] {
    return std::vector<std::pair<std::string, double>>{{"state=\"running\"", plan_gate.running()},
                                                       {"state=\"waiting\"", plan_gate.waiting()}};
  });
  metrics_.add_gauge("olivia_plans_in_flight", "POST /v1/plan requests being handled (waiting, computing or answering).",
                     [this] { return std::vector<std::pair<std::string, double>>{{"", metrics_.in_flight("plan")}}; });
  metrics_.add_gauge("olivia_llu_buffer_images", "LLU buffer: images by status and frames waiting to be stored.", [this, &buffer] {
    std::vector<std::pair<std::string, double>> v;
    try {
      db_->read([&](store::Reader& c) {
        for (const auto st : {store::ImageStatus::kBuffered, store::ImageStatus::kCaptioned,
                              store::ImageStatus::kTrained, store::ImageStatus::kRejected}) {
          v.emplace_back(std::string("status=\"") + store::to_string(st) + "\"",
                         static_cast<double>(store::count_images(c, st)));
        }
      });
    } catch (const std::exception&) {
    }
    v.emplace_back("status=\"queued\"", static_cast<double>(buffer.depth()));
    return v;
  });
  metrics_.add_counter("olivia_llu_frames_total", "Plan frames offered to the LLU buffer, by what became of them.", [&buffer] {
    const auto n = buffer.counts();
    return std::vector<std::pair<std::string, double>>{
        {"outcome=\"stored\"", static_cast<double>(n.stored)},
        {"outcome=\"duplicate\"", static_cast<double>(n.duplicate)},
        {"outcome=\"queue_full\"", static_cast<double>(n.queue_full)},
        {"outcome=\"sampled_out\"", static_cast<double>(n.sampled_out)},
        {"outcome=\"failed\"", static_cast<double>(n.failed)}};
  });
  if (teacher_job_) {
    metrics_.add_counter("olivia_teacher_captions_total", "Images the teacher VLM captioned or failed to caption.", [this] {
      const auto n = teacher_job_->counts();
      return std::vector<std::pair<std::string, double>>{{"outcome=\"captioned\"", static_cast<double>(n.captioned)},
                                                         {"outcome=\"failed\"", static_cast<double>(n.failed)}};
    });
  }
  metrics_.add_gauge("olivia_jobs", "Jobs by state.", [this] {
    std::vector<std::pair<std::string, double>> v;
    try {
      for (const auto& [state, n] : db_->read([](store::Reader& r) { return store::count_jobs_by_state(r); })) {
        v.emplace_back(std::string("state=\"") + store::to_string(state) + "\"", static_cast<double>(n));
      }
    } catch (const std::exception&) {
    }
    return v;
  });
  metrics_.add_gauge("olivia_bank_captions", "Captions in the text bank D_T of the served model.", [this] {
    std::vector<std::pair<std::string, double>> v;
    if (auto m = models_->current()) v.emplace_back("", m->bank ? static_cast<double>(m->bank->size()) : 0.0);
    return v;
  });
  metrics_.add_gauge("olivia_model_info", "The active model version (value 1).", [this] {
    std::vector<std::pair<std::string, double>> v;
    if (auto m = models_->current()) v.emplace_back("version=\"" + m->version + "\"", 1);
    return v;
  });
  metrics_.add_gauge("olivia_build_info", "The daemon's version and git commit (value 1).", [] {
    return std::vector<std::pair<std::string, double>>{
        {std::string("version=\"") + kVersion + "\",commit=\"" + kGitCommit + "\"", 1}};
  });
  metrics_.add_gauge("olivia_data_free_bytes",
                     "Bytes free for the daemon on the file system of the data directory (statvfs f_bavail).", [this] {
    std::vector<std::pair<std::string, double>> v;
    if (const auto n = store::free_bytes(config_.data_dir)) v.emplace_back("", static_cast<double>(*n));
    return v;
  });
  metrics_.add_gauge("olivia_store_full",
                     "1 while the data directory's file system refuses writes for want of space (writes answer 507).",
                     [this] { return std::vector<std::pair<std::string, double>>{{"", storage_state().full() ? 1.0 : 0.0}}; });
  metrics_.add_gauge("olivia_ready", "1 when /readyz answers 200.", [this] {
    return std::vector<std::pair<std::string, double>>{{"", not_ready_reason().empty() ? 1.0 : 0.0}};
  });
  add_process_metrics(metrics_);
}

App::~App() {
  wait_model_load();
  stop_background();
}

void App::stop_background() {
  if (jobs_) jobs_->stop();
  if (plans_) plans_->stop();
}

void App::start_model_load() {
  models_->start_load([this] { jobs_->start(); });
}

void App::wait_model_load() { models_->wait_load(); }

store::WriteProbe App::storage_state() {
  // /readyz and /metrics may be polled often: probed at most every 5 s while writes work,
  // every second while they fail (so recovery shows soon after space is freed).
  const auto now = std::chrono::steady_clock::now();
  std::lock_guard lock(state_mu_);
  const auto every = storage_probe_.ok() ? std::chrono::seconds(5) : std::chrono::seconds(1);
  if (now - storage_checked_at_ > every) {
    storage_probe_ = store::probe_write(fs::path(config_.data_dir) / "blobs");
    storage_checked_at_ = now;
  }
  return storage_probe_;
}

std::string App::not_ready_reason() const {
  if (draining_) return "draining: shutting down";
  return models_->load_error();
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
    std::snprintf(buf, sizeof buf, "-%06llx", static_cast<unsigned long long>(++request_counter_));
    req.request_id = request_id_prefix_ + buf;
  }
  std::string route_name = "unmatched";
  std::string log_detail;
  Response res;
  try {
    auto m = router_.match(req.method, req.path, req.path_params);
    if (m.route) route_name = m.route->name;
    // Before anything else: a Host that is not this daemon's, and (without tokens) a
    // browser's request from another site, reach no route (origin_guard.hpp).
    if (auto refused = refuse_foreign_request(req, config_, auth_->enabled())) {
      res = std::move(*refused);
      log_detail = "refused: host '" + req.header("host").substr(0, 100) + "', origin '" +
                   req.header("origin").substr(0, 100) + "', sec-fetch-site '" +
                   req.header("sec-fetch-site").substr(0, 20) + "'";
    } else if (!m.route) {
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
      if (allowed) {
        const Metrics::InFlight flight(metrics_, route_name);
        // POSTs that create things honour an Idempotency-Key (idempotency.hpp).
        res = with_idempotency(*db_, req, *m.route, [&] { return m.route->handler(req); });
      }
    }
  } catch (const store::StorageFullError& e) {
    // A full disk is the operator's to fix, not a bug: 507 naming the data directory; the
    // log line carries the OS error. Nothing is remembered: the next write simply tries.
    res = error_response(507, "insufficient_storage",
                         "the data directory " + config_.data_dir +
                             " is full: nothing was stored; writes resume once space is freed there");
    log_detail = e.what();
    std::lock_guard lock(state_mu_);
    storage_checked_at_ = {};  // /readyz and /metrics probe again at their next call
  } catch (...) {
    res = error_response_for_exception(std::current_exception(), &log_detail);
  }
  res.headers.emplace_back("X-Request-Id", req.request_id);
  res.headers.emplace_back("X-Content-Type-Options", "nosniff");  // answers are what their type says
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  metrics_.observe_request(route_name, req.method, res.status, ms);
  // The access log (--access-log): every error, and all or 1 in N successes.
  const auto level = res.status >= 500 && res.status != 503 ? LogLevel::kError : LogLevel::kInfo;
  if (const auto weight = access_log_weight(res.status); weight > 0 && log_enabled(level)) {
    nlohmann::json fields = {{"request_id", req.request_id}, {"method", req.method}, {"path", req.path},
                             {"route", route_name}, {"status", res.status}, {"ms", ms},
                             {"bytes_in", req.body.size()}, {"bytes_out", res.body.size()},
                             {"remote", req.remote_addr}, {"actor", req.actor}};
    if (weight > 1) fields["sample"] = weight;  // this line stands for `weight` successful requests
    if (!log_detail.empty()) fields["detail"] = log_detail;
    log(level, "request", std::move(fields));
  }
  return res;
}

void App::register_service_routes() {
  router_.add({"GET", "/healthz", Role::kNone, "healthz", [](Request&) {
                 return Response::json({{"status", "ok"}, {"version", kVersion}, {"commit", kGitCommit}});
               }});
  router_.add({"GET", "/readyz", Role::kNone, "readyz", [this](Request&) {
                 auto reason = not_ready_reason();
                 const auto store = storage_state();
                 if (reason.empty() && !store.ok() && !store.full()) {
                   reason = "blob store not writable (uploads and buffered frames would fail): " + store.message;
                 }
                 if (!reason.empty()) return error_response(503, "overloaded", reason);
                 // A full disk degrades the store, not planning: still ready (SECURITY.md,
                 // "Operations"), with the condition named for the operator.
                 auto m = models_->current();
                 nlohmann::json j = {{"status", "ready"}, {"model_version", m ? m->version : std::string()},
                                     {"store", store.full() ? "full" : "ok"}};
                 if (store.full()) {
                   j["store_message"] = "the data directory " + config_.data_dir + " is full (" + store.message +
                                        "): writes answer 507 until space is freed";
                 }
                 return Response::json(j);
               }});
  router_.add({"GET", "/metrics", Role::kNone, "metrics", [this](Request&) {
                 return Response::text(metrics_.render(), "text/plain; version=0.0.4; charset=utf-8");
               }});
  router_.add({"GET", "/v1/openapi.json", Role::kNone, "openapi", [](Request&) {
                 return Response::text(openapi_spec(), "application/json");
               }});
}

}  // namespace olivia::server
