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
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const int workers = config_.plan_workers > 0 ? config_.plan_workers : cores;
  plan_gate_ = std::make_unique<AdmissionGate>(std::min(workers, config_.threads), config_.plan_queue_depth);
  buffer_ = std::make_unique<LluBuffer>(*db_, *blobs_, config_.llu_dedup_cosine,
                                        static_cast<std::size_t>(config_.buffer_queue));
  jobs_ = std::make_unique<JobRunner>(*db_, config_.job_lease_seconds, 2);
  if (!config_.teacher_url.empty()) {
    TeacherConfig tc;
    tc.url = config_.teacher_url;
    tc.model = config_.teacher_model;
    tc.prompt = config_.teacher_prompt;
    if (const char* key = std::getenv(config_.teacher_key_env.c_str())) tc.api_key = key;
    teacher_ = std::make_unique<Teacher>(tc);
    teacher_job_ = std::make_unique<TeacherJob>(*teacher_, *db_, *blobs_,
                                                [this](std::int64_t id) { caption_changed(id); });
  }
  forget_unfinished_idempotent_requests(*db_);
  metrics_.add_gauge("olivia_plan_queue_requests",
                     "Requests (plan, retrieve, embed) computing in a plan slot or waiting for one.", [this] {
    return std::vector<std::pair<std::string, double>>{{"state=\"running\"", plan_gate_->running()},
                                                       {"state=\"waiting\"", plan_gate_->waiting()}};
  });
  metrics_.add_gauge("olivia_plans_in_flight", "POST /v1/plan requests being handled (waiting, computing or answering).",
                     [this] { return std::vector<std::pair<std::string, double>>{{"", metrics_.in_flight("plan")}}; });
  metrics_.add_gauge("olivia_llu_buffer_images", "LLU buffer: images by status and frames waiting to be stored.", [this] {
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
    v.emplace_back("status=\"queued\"", static_cast<double>(buffer_->depth()));
    return v;
  });
  metrics_.add_counter("olivia_llu_frames_total", "Plan frames offered to the LLU buffer, by what became of them.", [this] {
    const auto n = buffer_->counts();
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
    if (auto m = model_.get()) v.emplace_back("", m->bank ? static_cast<double>(m->bank->size()) : 0.0);
    return v;
  });
  metrics_.add_gauge("olivia_model_info", "The active model version (value 1).", [this] {
    std::vector<std::pair<std::string, double>> v;
    if (auto m = model_.get()) v.emplace_back("version=\"" + m->version + "\"", 1);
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
  register_service_routes();
  register_feature_routes();
  register_job_handlers();
}

void App::register_job_handlers() {
  jobs_->add_handler("rebuild_bank", [this](JobContext& ctx) { return run_rebuild_bank(ctx); });
  jobs_->add_handler("llu_update", [this](JobContext& ctx) { return run_llu_update(ctx); });
  jobs_->add_handler("train", [this](JobContext& ctx) { return run_train(ctx); });
  // Registered with or without a teacher: a teacher_run job queued by an earlier run
  // that had one fails with a reason instead of an unknown kind.
  jobs_->add_handler("teacher_run", [this](JobContext& ctx) {
    if (!teacher_job_) {
      throw Error(ErrorKind::kConflict, "no teacher is configured (--teacher-url): this daemon cannot run teacher_run jobs");
    }
    return teacher_job_->run(ctx);
  });
}

App::~App() {
  wait_model_load();
  stop_background();
}

void App::stop_background() {
  if (jobs_) jobs_->stop();
  if (buffer_) buffer_->stop();
}

std::shared_ptr<const ServingModel> App::serving() const {
  auto m = model_.get();
  if (!m) throw Error(ErrorKind::kUnavailable, not_ready_reason().empty() ? "no model loaded" : not_ready_reason());
  return m;
}

void App::publish(std::shared_ptr<const ServingModel> m) { model_.set(std::move(m)); }

fs::path App::models_dir() const { return fs::path(config_.data_dir) / "models"; }

AdmissionGate::Ticket AdmissionGate::try_enter(std::chrono::milliseconds max_wait) {
  std::unique_lock lock(mu_);
  if (const auto free = std::find(busy_.begin(), busy_.end(), false); free != busy_.end() && queue_.empty()) {
    *free = true;
    return Ticket(this, static_cast<int>(free - busy_.begin()));
  }
  if (static_cast<int>(queue_.size()) >= queue_max_) return Ticket(nullptr, -1);
  Waiter me;
  queue_.push_back(&me);
  // release() hands its slot over (it stays busy) and sets `granted`.
  if (me.cv.wait_for(lock, max_wait, [&] { return me.granted; })) return Ticket(this, me.slot);
  queue_.erase(std::find(queue_.begin(), queue_.end(), &me));
  return Ticket(nullptr, -1);
}

void AdmissionGate::release(int slot) {
  std::lock_guard lock(mu_);
  if (queue_.empty()) {
    busy_[static_cast<std::size_t>(slot)] = false;
    return;
  }
  Waiter* next = queue_.front();
  queue_.pop_front();
  next->granted = true;
  next->slot = slot;
  next->cv.notify_one();  // under the lock: `next` lives on its thread's stack until it wakes
}

int AdmissionGate::running() const {
  std::lock_guard lock(mu_);
  return static_cast<int>(std::count(busy_.begin(), busy_.end(), true));
}

int AdmissionGate::waiting() const {
  std::lock_guard lock(mu_);
  return static_cast<int>(queue_.size());
}

fs::path App::resolve_model_dir(std::string& version, bool& from_store) const {
  from_store = false;
  if (!config_.model_dir.empty()) {
    version = fs::path(config_.model_dir).filename().string();
    return config_.model_dir;
  }
  const auto active = db_->read([](store::Reader& r) { return store::active_model(r); });
  if (active) {
    from_store = true;
    version = active->version;
    fs::path dir = active->dir;
    return dir.is_absolute() ? dir : fs::path(config_.data_dir) / dir;
  }
  version = "default";
  return OLIVIA_DEFAULT_MODEL_DIR;
}

std::shared_ptr<const ServingModel> App::load_fallback(const std::string& failed, const std::string& reason) {
  // The active version's ancestors first (what it was fine-tuned from), then every
  // other stored version, newest first.
  auto candidates = db_->read([&](store::Reader& c) {
    std::vector<store::ModelRecord> out;
    std::set<std::string> seen{failed};
    auto rec = store::get_model(c, failed);
    while (rec && rec->parent && !seen.count(*rec->parent)) {
      seen.insert(*rec->parent);
      rec = store::get_model(c, *rec->parent);
      if (rec) out.push_back(*rec);
    }
    auto all = store::list_models(c);
    for (auto it = all.rbegin(); it != all.rend(); ++it) {
      if (seen.insert(it->version).second) out.push_back(*it);
    }
    return out;
  });
  log_error("the active model version cannot be loaded; trying the others", {{"version", failed}, {"reason", reason}});
  for (const auto& rec : candidates) {
    fs::path dir = rec.dir;
    if (!dir.is_absolute()) dir = fs::path(config_.data_dir) / dir;
    try {
      auto m = load_serving_model(fs::absolute(dir), rec.version);
      db_->write([&](store::Writer& c) {
        store::set_active_model(c, rec.version);
        store::audit(c, "startup", "model.activate", "model:" + rec.version,
                     {{"fallback_from", failed}, {"reason", reason.substr(0, 500)}});
      });
      log_warn("serving a fallback model version", {{"version", rec.version}, {"instead_of", failed}});
      return m;
    } catch (const std::exception& e) {
      log_warn("fallback version cannot be loaded either", {{"version", rec.version}, {"reason", e.what()}});
    }
  }
  throw Error(ErrorKind::kUnavailable, "active version '" + failed + "' cannot be loaded (" + reason +
                                           ") and no other stored version loads");
}

void App::start_model_load() {
  wait_model_load();
  loader_ = std::thread([this] {
    std::string version;
    try {
      bool from_store = false;
      auto dir = fs::absolute(resolve_model_dir(version, from_store));
      auto t0 = std::chrono::steady_clock::now();
      std::shared_ptr<const ServingModel> m;
      try {
        m = load_serving_model(dir, version);
      } catch (const std::exception& e) {
        if (!from_store) throw;  // --model or the default: what the operator asked for, or nothing
        m = load_fallback(version, e.what());
        version = m->version;
        dir = m->dir;
      }
      if (!from_store) {
        // Register the version (the bundled default or --model) so that fine-tunes have
        // a parent and a rollback target.
        db_->write([&](store::Writer& c) {
          if (!store::get_model(c, version)) {
            store::ModelRecord rec;
            rec.version = version;
            rec.dir = dir.string();
            rec.card = m->card();
            store::insert_model(c, rec);
          }
          auto act = store::active_model(c);
          if (!act || act->version != version) {
            store::set_active_model(c, version);
            store::audit(c, "startup", "model.activate", "model:" + version, {{"dir", dir.string()}});
          }
        });
      }
      {
        std::lock_guard lock(bank_mu_);
        m = m->with_bank(bank_for(*m, false));
        publish(m);
      }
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
    jobs_->start();
  });
}

void App::wait_model_load() {
  if (loader_.joinable()) loader_.join();
}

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
                 auto m = model_.get();
                 nlohmann::json j = {{"status", "ready"}, {"model_version", m->version},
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
  register_web_routes(*this, config_.web_dir);  // the operator console (web/)
}

}  // namespace olivia::server
