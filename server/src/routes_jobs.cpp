// Jobs (operator role): create, list, get, server-sent progress events, cancel.
// Kinds: llu_update, rebuild_bank, train (job_*.cpp) and teacher_run (teacher.cpp).
#include <thread>

#include "inputs.hpp"
#include "routes.hpp"

namespace olivia::server {

namespace {

store::JobRecord job_or_404(App& app, std::int64_t id) {
  auto j = app.db().read([&](store::Reader& c) { return store::get_job(c, id); });
  if (!j) throw HttpError(ErrorKind::kNotFound, "job " + std::to_string(id) + " does not exist");
  return *j;
}

Response create_job(App& app, Request& req) {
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
  if (kind == "teacher_run") {
    // The same job POST /v1/teacher:run queues: params {"image_ids"} or {"limit"}, the
    // images chosen now.
    if (!app.teacher()) {
      throw HttpError(ErrorKind::kConflict, "kind: no teacher is configured (--teacher-url); operators caption instead");
    }
    params = teacher_run_params(app.db(), params, app.config().llu_batch);
  }
  auto job = app.db().write([&](store::Writer& c) {
    if (store::job_pending(c, kind)) {
      throw HttpError(ErrorKind::kConflict, "kind: a " + kind + " job is already queued or running");
    }
    const auto id = store::enqueue_job(c, kind, params);
    store::audit(c, req.actor, "job.create", "job:" + std::to_string(id), {{"kind", kind}});
    return *store::get_job(c, id);
  });
  app.jobs().wake();
  return Response::json(job.to_json(), 201);
}

Response list_jobs(App& app, Request& req) {
  store::JobFilter f;
  if (auto s = req.query_param("state"); s && !s->empty()) {
    f.state = store::parse_job_state(*s);
    if (!f.state) bad_request("state: expected queued, running, succeeded, failed or cancelled");
  }
  if (auto k = req.query_param("kind"); k && !k->empty()) {
    if (!store::valid_job_kind(*k)) bad_request("kind: expected llu_update, rebuild_bank, train or teacher_run");
    f.kind = *k;
  }
  const auto p = page_from(req, app.config().max_list_limit);
  auto items = app.db().read([&](store::Reader& c) { return store::list_jobs(c, f, one_more(p)); });
  return Response::json(page_json("jobs", items, p));
}

Response get_job(App& app, Request& req) { return Response::json(job_or_404(app, id_param(req)).to_json()); }

// At most this many event streams at once: each holds an HTTP worker.
std::atomic<int> g_streams{0};

Response job_events(App& app, Request& req) {
  const auto id = id_param(req);
  job_or_404(app, id);
  const int cap = std::max(1, app.config().threads / 4);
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
  App* a = &app;
  Response r;
  r.content_type = "text/event-stream";
  r.headers.emplace_back("Cache-Control", "no-cache");
  r.headers.emplace_back("X-Accel-Buffering", "no");
  r.stream = [a, id, st](std::string& chunk) -> bool {
    if (st->done) return false;
    for (int polls = 0; polls < 40; ++polls) {  // up to ~10 s per chunk, then a keep-alive comment
      if (a->draining()) {
        chunk = "event: end\ndata: {\"reason\": \"server shutting down\"}\n\n";
        st->done = true;
        return false;
      }
      std::optional<store::JobRecord> job;
      try {
        job = a->db().read([&](store::Reader& c) { return store::get_job(c, id); });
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

Response cancel_job(App& app, Request& req) {
  const auto id = id_param(req);
  auto state = app.db().write([&](store::Writer& c) {
    auto before = store::get_job(c, id);
    if (!before) throw HttpError(ErrorKind::kNotFound, "job " + std::to_string(id) + " does not exist");
    if (before->finished()) throw HttpError(ErrorKind::kConflict, "job " + std::to_string(id) + " already " + store::to_string(before->state));
    auto s = store::request_cancel(c, id);
    store::audit(c, req.actor, "job.cancel", "job:" + std::to_string(id), {{"state", before->state}});
    return *s;
  });
  auto job = job_or_404(app, id);
  auto j = job.to_json();
  const bool done = state == store::JobState::kCancelled;
  j["cancel"] = done ? "done" : "requested";
  return Response::json(j, done ? 200 : 202);
}

}  // namespace

void register_job_routes(App& app) {
  App* a = &app;
  auto add = [&](const char* method, const char* path, const char* name, Response (*fn)(App&, Request&)) {
    app.add_route({method, path, Role::kOperator, name, [a, fn](Request& r) { return fn(*a, r); }});
  };
  add("POST", "/v1/jobs", "jobs_create", create_job);
  add("GET", "/v1/jobs", "jobs_list", list_jobs);
  add("GET", "/v1/jobs/{id}", "job_get", get_job);
  add("GET", "/v1/jobs/{id}/events", "job_events", job_events);
  add("POST", "/v1/jobs/{id}/cancel", "job_cancel", cancel_job);
}

}  // namespace olivia::server
