// Jobs (operator role): create, list, get, server-sent progress events, cancel.
// Kinds: llu_update, rebuild_bank, train (job_*.cpp) and teacher_run (teacher.cpp).
#include <thread>

#include "inputs.hpp"
#include "olivia/server/job_service.hpp"
#include "routes.hpp"

namespace olivia::server {

namespace {

// What the handlers use: the job service, the config's limits, and whether the daemon
// is draining (event streams end then).
struct JobRoutes {
  JobService& jobs;
  const ServerConfig& config;
  const std::atomic<bool>& draining;
};

store::JobRecord job_or_404(JobRoutes& r, std::int64_t id) {
  auto j = r.jobs.get(id);
  if (!j) throw HttpError(ErrorKind::kNotFound, "job " + std::to_string(id) + " does not exist");
  return *j;
}

Response create_job(JobRoutes& r, Request& req) {
  const auto j = json_body(req);
  const auto kind = str_field(j, "kind", "kind", true, 32);
  if (!store::valid_job_kind(kind)) bad_request("kind: expected llu_update, rebuild_bank, train or teacher_run");
  nlohmann::json params = nlohmann::json::object();
  if (const auto* p = field(j, "params")) {
    if (!p->is_object()) bad_request("params: expected an object");
    params = *p;
  }
  if (kind == "train") {
    if (field(params, "epochs")) int_field(params, "epochs", "params.epochs", true, 1, 1000);
    if (field(params, "batch")) int_field(params, "batch", "params.batch", true, 2, 1024);
    if (field(params, "max_images")) int_field(params, "max_images", "params.max_images", true, 6, 1000000);
    if (field(params, "seed")) int_field(params, "seed", "params.seed", true, 0, INT32_MAX);
    if (field(params, "lr")) {
      const double lr = num_field(params, "lr", "params.lr", true);
      if (lr < 0 || lr > 1) bad_request("params.lr: outside [0, 1]");
    }
  }
  if (kind == "llu_update") {
    if (field(params, "steps")) int_field(params, "steps", "params.steps", true, 1, 100000);
    if (field(params, "lr")) {
      const double lr = num_field(params, "lr", "params.lr", true);
      if (lr < 0 || lr > 1) bad_request("params.lr: outside [0, 1]");
    }
    if (const auto* ids = field(params, "image_ids")) {
      if (!ids->is_array()) bad_request("params.image_ids: expected an array of integers");
      for (std::size_t i = 0; i < ids->size(); ++i) {
        if (!(*ids)[i].is_number_integer()) bad_request("params.image_ids[" + std::to_string(i) + "]: expected an integer");
      }
    }
  }
  // teacher_run: the same job POST /v1/teacher:run queues, params {"image_ids"} or
  // {"limit"}, the images chosen when it is created (JobService::create).
  return Response::json(r.jobs.create(kind, params, req.actor).to_json(), 201);
}

Response list_jobs(JobRoutes& r, Request& req) {
  store::JobFilter f;
  if (auto s = req.query_param("state"); s && !s->empty()) {
    f.state = store::parse_job_state(*s);
    if (!f.state) bad_request("state: expected queued, running, succeeded, failed or cancelled");
  }
  if (auto k = req.query_param("kind"); k && !k->empty()) {
    if (!store::valid_job_kind(*k)) bad_request("kind: expected llu_update, rebuild_bank, train or teacher_run");
    f.kind = *k;
  }
  const auto p = page_from(req, r.config.max_list_limit);
  auto items = r.jobs.list(f, one_more(p));
  return Response::json(page_json("jobs", items, p));
}

Response get_job(JobRoutes& r, Request& req) { return Response::json(job_or_404(r, id_param(req)).to_json()); }

// At most this many event streams at once: each holds an HTTP worker.
std::atomic<int> g_streams{0};

Response job_events(JobRoutes& jr, Request& req) {
  const auto id = id_param(req);
  job_or_404(jr, id);
  const int cap = std::max(1, jr.config.threads / 4);
  if (g_streams.fetch_add(1) >= cap) {
    g_streams.fetch_sub(1);
    return error_response(429, "overloaded", "too many event streams open (" + std::to_string(cap) + "); poll GET /v1/jobs/{id}");
  }
  struct State {
    std::string last;
    bool done = false;
    std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now(), last_sent = started;
    ~State() { g_streams.fetch_sub(1); }
  };
  auto st = std::make_shared<State>();
  JobRoutes* a = &jr;
  Response r;
  r.content_type = "text/event-stream";
  r.headers.emplace_back("Cache-Control", "no-cache");
  r.headers.emplace_back("X-Accel-Buffering", "no");
  r.stream = [a, id, st](std::string& chunk) -> bool {
    if (st->done) return false;
    for (int polls = 0; polls < 40; ++polls) {  // up to ~10 s per chunk, then a keep-alive comment
      if (a->draining) {
        chunk = "event: end\ndata: {\"reason\": \"server shutting down\"}\n\n";
        st->done = true;
        return false;
      }
      std::optional<store::JobRecord> job;
      try {
        job = a->jobs.get(id);
      } catch (const std::exception&) {
      }
      if (!job) {
        chunk = "event: end\ndata: {\"reason\": \"job deleted\"}\n\n";
        st->done = true;
        return false;
      }
      auto body = job->to_json().dump();
      if (body != st->last) {
        st->last = body;
        chunk = "event: progress\ndata: " + body + "\n\n";
        if (job->finished()) {
          chunk += "event: end\ndata: " + body + "\n\n";
          st->done = true;
          return false;
        }
        return true;
      }
      if (std::chrono::steady_clock::now() - st->started > std::chrono::hours(1)) {
        chunk = "event: end\ndata: {\"reason\": \"stream time limit; reconnect\"}\n\n";
        st->done = true;
        return false;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(250));
    }
    chunk = ": keep-alive\n\n";
    return true;
  };
  return r;
}

Response cancel_job(JobRoutes& r, Request& req) {
  auto [job, done] = r.jobs.cancel(id_param(req), req.actor);
  auto j = job.to_json();
  j["cancel"] = done ? "done" : "requested";
  return Response::json(j, done ? 200 : 202);
}

}  // namespace

void register_job_routes(Router& router, JobService& jobs, const ServerConfig& config,
                         const std::atomic<bool>& draining) {
  // Lives as long as the router (event streams point into it while the daemon runs).
  const auto r = std::make_shared<JobRoutes>(JobRoutes{jobs, config, draining});
  add_route(router, r, "POST", "/v1/jobs", Role::kOperator, "jobs_create", create_job);
  add_route(router, r, "GET", "/v1/jobs", Role::kOperator, "jobs_list", list_jobs);
  add_route(router, r, "GET", "/v1/jobs/{id}", Role::kOperator, "job_get", get_job);
  add_route(router, r, "GET", "/v1/jobs/{id}/events", Role::kOperator, "job_events", job_events);
  add_route(router, r, "POST", "/v1/jobs/{id}/cancel", Role::kOperator, "job_cancel", cancel_job);
}

}  // namespace olivia::server
