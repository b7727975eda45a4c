// Idempotency-Key: reservation, recorded answers and their replay (idempotency.hpp).
#include "olivia/server/idempotency.hpp"

#include <optional>
#include <set>

#include "olivia/server/auth.hpp"
#include "olivia/server/jobs.hpp"
#include "olivia/server/log.hpp"
#include "olivia/store/idempotency.hpp"

namespace olivia::server {

namespace {

// A reservation older than this is taken to be abandoned (its request cannot still be
// running: request bodies and handlers are bounded far below it) and is reclaimed.
constexpr double kAbandonedAfterS = 3600;

// Length-prefixed, so that no two different requests serialise alike.
void add_field(std::string& out, const std::string& v) {
  out += std::to_string(v.size());
  out += ':';
  out += v;
  out += '\n';
}

// What makes two requests "the same": method, path, query, content type and body. A
// multipart body counts by its parts: a client library draws a new boundary for each
// try of the same upload.
std::string fingerprint(const Request& req) {
  std::string s;
  add_field(s, req.method);
  add_field(s, req.path);
  for (const auto& [k, v] : req.query) {
    add_field(s, k);
    add_field(s, v);
  }
  if (req.is_multipart()) {
    add_field(s, "multipart/form-data");
    for (const auto& p : req.parts) {
      add_field(s, p.name);
      add_field(s, p.filename);
      add_field(s, p.content_type);
      add_field(s, p.content);
    }
  } else {
    add_field(s, req.header("content-type"));
    add_field(s, req.body);
  }
  return sha256_hex(s);
}

Response replay(int status, const std::string& content_type, const std::string& headers, std::string body) {
  Response r;
  r.status = status;
  r.content_type = content_type;
  r.body = std::move(body);
  const auto h = nlohmann::json::parse(headers, nullptr, false);
  if (h.is_array()) {
    for (const auto& pair : h) {
      if (pair.is_array() && pair.size() == 2 && pair[0].is_string() && pair[1].is_string()) {
        r.headers.emplace_back(pair[0].get<std::string>(), pair[1].get<std::string>());
      }
    }
  }
  r.headers.emplace_back("Idempotent-Replayed", "true");
  return r;
}

// Drops the reservation of a request whose answer is not kept. Never throws: it runs
// on the way out of a failed request too.
void release(store::Database& db, const std::string& principal, const std::string& key) {
  try {
    db.write([&](store::Writer& w) { store::release_idempotency_key(w, principal, key); });
  } catch (const std::exception& e) {
    log_warn("could not release an Idempotency-Key", {{"principal", principal}, {"detail", e.what()}});
  }
}

}  // namespace

bool honours_idempotency_key(const std::string& route_name) {
  static const std::set<std::string> routes = {"jobs_create",   "teacher_run",     "bank_rebuild",
                                               "images_upload", "caption_create",  "captions_import"};
  return routes.count(route_name) > 0;
}

std::string idempotency_key_problem(const std::string& key) {
  if (key.empty()) return "empty; expected 1 to 255 printable ASCII characters";
  if (key.size() > 255) return "longer than 255 characters";
  for (unsigned char ch : key) {
    if (ch < 0x20 || ch > 0x7e) return "expected printable ASCII characters only (0x20-0x7e)";
  }
  return "";
}

Response with_idempotency(store::Database& db, const Request& req, const Route& route,
                          const std::function<Response()>& handler, const IdempotencyLimits& limits) {
  if (req.method != "POST" || !honours_idempotency_key(route.name)) return handler();
  const auto header = req.headers.find("idempotency-key");
  if (header == req.headers.end()) return handler();
  const std::string& key = header->second;
  if (const auto problem = idempotency_key_problem(key); !problem.empty()) {
    return error_response(400, "invalid_request", "Idempotency-Key: " + problem);
  }
  const std::string fp = fingerprint(req);
  const std::string& principal = req.actor;
  const double now = unix_now();
  std::optional<Response> answered;
  db.write([&](store::Writer& w) {
    store::expire_idempotency_keys(w, now - limits.window_s);
    if (const auto kept = store::find_idempotency_key(w, principal, key)) {
      if (kept->fingerprint != fp) {
        answered = error_response(422, "idempotency_key_reused",
                                  "Idempotency-Key: already used for another request (method, path or body "
                                  "differ); send a new key for a new request");
        return;
      }
      if (kept->status != 0) {
        answered = replay(kept->status, kept->content_type, kept->headers_json, kept->body);
        return;
      }
      if (kept->created_at > now - kAbandonedAfterS) {
        answered = error_response(409, "idempotency_key_in_progress",
                                  "Idempotency-Key: the first request with this key is still running; "
                                  "retry later for its answer");
        answered->headers.emplace_back("Retry-After", "1");
        return;
      }
      // An abandoned reservation: taken over below.
    }
    store::reserve_idempotency_key(w, principal, key, fp, now, limits.per_principal);
  });
  if (answered) return std::move(*answered);

  Response res;
  try {
    res = handler();
  } catch (...) {
    release(db, principal, key);
    throw;
  }
  if (res.status < 200 || res.status >= 300 || res.stream || res.body.size() > limits.max_answer_bytes) {
    release(db, principal, key);
    return res;
  }
  try {
    nlohmann::json headers = nlohmann::json::array();
    for (const auto& [name, value] : res.headers) headers.push_back({name, value});
    db.write([&](store::Writer& w) {
      store::record_idempotent_answer(w, principal, key, res.status, res.content_type, headers.dump(), res.body);
    });
  } catch (const std::exception& e) {
    // The work is done and its answer goes out; only a retry would do it again.
    log_warn("could not record the answer of an Idempotency-Key", {{"principal", principal}, {"detail", e.what()}});
    release(db, principal, key);
  }
  return res;
}

void forget_unfinished_idempotent_requests(store::Database& db) {
  try {
    const int n = db.write([](store::Writer& w) { return store::forget_reservations(w); });
    if (n > 0) log_info("forgot Idempotency-Keys whose request never finished", {{"count", n}});
  } catch (const std::exception& e) {
    log_warn("could not clear unfinished Idempotency-Keys", {{"detail", e.what()}});
  }
}

}  // namespace olivia::server
