#include "olivia/client/client.hpp"

#include <httplib.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <thread>

#include "olivia/client/errors.hpp"
#include "olivia/version.hpp"

namespace olivia::client {

namespace {
ErrorKind kind_for_status(int status) {
  switch (status) {
    case 0: return ErrorKind::kUnavailable;
    case 400: return ErrorKind::kInvalidArgument;
    case 401: return ErrorKind::kUnauthorized;
    case 403: return ErrorKind::kForbidden;
    case 404: return ErrorKind::kNotFound;
    case 405: return ErrorKind::kUnsupported;
    case 409: return ErrorKind::kConflict;
    case 413: return ErrorKind::kTooLarge;
    case 415: return ErrorKind::kUnsupported;
    case 422: return ErrorKind::kInvalidArgument;
    case 429: return ErrorKind::kOverloaded;
    case 503: return ErrorKind::kUnavailable;
    default: return ErrorKind::kInternal;
  }
}
}  // namespace

ClientError::ClientError(int status, std::string type, const std::string& message)
    : Error(kind_for_status(status), message), status_(status), type_(std::move(type)) {}

void throw_client_error(int status, const std::string& type, const std::string& message) {
  if (status == 0) throw UnreachableError(status, type, message);
  if (type == "bad_response") throw BadResponseError(status, type, message);
  switch (status) {
    case 400: throw InvalidRequestError(status, type, message);
    case 401: throw UnauthorizedError(status, type, message);
    case 403: throw ForbiddenError(status, type, message);
    case 404: throw NotFoundError(status, type, message);
    case 405: throw MethodNotAllowedError(status, type, message);
    case 409: throw ConflictError(status, type, message);
    case 413: throw PayloadTooLargeError(status, type, message);
    case 415: throw UnsupportedMediaTypeError(status, type, message);
    case 429:
    case 503: throw OverloadedError(status, type, message);
    default: break;
  }
  if (status >= 500) throw ServerError(status, type, message);
  throw ClientError(status, type, message);
}

nlohmann::json Response::json() const {
  try {
    return nlohmann::json::parse(body);
  } catch (const nlohmann::json::exception& e) {
    throw BadResponseError(status, "bad_response", std::string("server sent invalid JSON: ") + e.what());
  }
}

namespace {
// "olivia/VERSION": the daemon's log and a proxy's can tell the project's client apart.
std::string user_agent() { return std::string("olivia/") + kVersion; }

void configure(httplib::Client& h, const ClientConfig& c, std::chrono::milliseconds read_timeout) {
  h.set_connection_timeout(c.connect_timeout);
  h.set_read_timeout(read_timeout);
  h.set_write_timeout(c.read_timeout);
  h.set_keep_alive(true);
  if (!c.token.empty()) h.set_bearer_token_auth(c.token.c_str());
  h.set_default_headers({{"User-Agent", user_agent()}});
}
}  // namespace

struct Client::Impl {
  httplib::Client http;
  explicit Impl(const std::string& server) : http(server) {}
};

Client::Client(ClientConfig config) : config_(std::move(config)) {
  if (config_.server.find("://") == std::string::npos) config_.server = "http://" + config_.server;
  while (config_.server.size() > 8 && config_.server.back() == '/') config_.server.pop_back();
  impl_ = std::make_unique<Impl>(config_.server);
  configure(impl_->http, config_, config_.read_timeout);
}

Client::~Client() = default;

std::chrono::milliseconds retry_wait(const ClientConfig& cfg, int attempt,
                                     std::optional<std::chrono::milliseconds> retry_after, double u) {
  const double cap = static_cast<double>(std::max<std::int64_t>(cfg.max_backoff.count(), 0));
  const double base = static_cast<double>(std::max<std::int64_t>(cfg.backoff.count(), 0));
  const double d = std::min(cap, base * std::ldexp(1.0, std::clamp(attempt, 0, 60)));
  double wait = d / 2 + std::clamp(u, 0.0, 1.0) * d / 2;
  if (retry_after) wait = std::max(wait, static_cast<double>(retry_after->count()));
  return std::chrono::milliseconds(static_cast<std::int64_t>(std::min(wait, cap)));
}

std::string new_idempotency_key() {
  std::random_device rd;
  char buf[33];
  std::snprintf(buf, sizeof buf, "%08x%08x%08x%08x", rd(), rd(), rd(), rd());
  return buf;
}

namespace {
// Retry-After in seconds (an HTTP-date or garbage counts as none), up to an hour.
std::optional<std::chrono::milliseconds> retry_after(const httplib::Response* res) {
  if (!res || !res->has_header("Retry-After")) return std::nullopt;
  const auto v = res->get_header_value("Retry-After");
  try {
    std::size_t used = 0;
    const long s = std::stol(v, &used);
    if (used == v.size() && s >= 0) return std::chrono::milliseconds(1000 * std::min<long>(s, 3600));
  } catch (const std::exception&) {
  }
  return std::nullopt;
}

// u in [0, 1) for the jitter, from a generator per thread seeded by the OS.
double jitter_draw() {
  thread_local std::mt19937_64 rng{(static_cast<std::uint64_t>(std::random_device{}()) << 32) ^ std::random_device{}()};
  return std::uniform_real_distribution<double>(0.0, 1.0)(rng);
}

void sleep_before_retry(const ClientConfig& cfg, int attempt, const httplib::Response* res) {
  std::this_thread::sleep_for(retry_wait(cfg, attempt, retry_after(res), jitter_draw()));
}

// The daemon's answer to a keyed POST whose first try still runs there (a try that
// timed out here, say): the retry waits, then gets the first try's answer.
bool key_in_progress(const httplib::Response& r) {
  return r.status == 409 && r.body.find("\"idempotency_key_in_progress\"") != std::string::npos;
}

enum class Retry { kNever, kYes, kKeyed };

// kNever: a POST without an Idempotency-Key (a lost answer may hide work done, so it is
// sent once). kKeyed: a POST with one, also retried while its key is in progress.
template <class Call>
Response with_retries(const ClientConfig& cfg, Retry retry, Call&& call) {
  const int max_retries = retry == Retry::kNever ? 0 : cfg.max_retries;
  for (int attempt = 0;; ++attempt) {
    httplib::Result res = call();
    const bool last = attempt >= max_retries;
    if (!res) {
      if (last) throw UnreachableError(0, "unreachable", cfg.server + ": " + httplib::to_string(res.error()));
      sleep_before_retry(cfg, attempt, nullptr);
    } else if ((res->status == 429 || res->status == 503 || (retry == Retry::kKeyed && key_in_progress(*res))) &&
               !last) {
      sleep_before_retry(cfg, attempt, &res.value());
    } else {
      Response r;
      r.status = res->status;
      r.content_type = res->get_header_value("Content-Type");
      r.body = std::move(res->body);
      return r;
    }
  }
}

httplib::Headers key_header(const std::string& key) {
  httplib::Headers h;
  if (!key.empty()) h.emplace("Idempotency-Key", key);
  return h;
}
}  // namespace

Response Client::get(const std::string& path) {
  return with_retries(config_, Retry::kYes, [&] { return impl_->http.Get(path.c_str()); });
}
Response Client::post(const std::string& path, const std::string& body, const std::string& ct) {
  return post(path, body, ct, config_.idempotency_keys ? new_idempotency_key() : std::string());
}
Response Client::post(const std::string& path, const std::string& body, const std::string& ct,
                      const std::string& idempotency_key) {
  const auto headers = key_header(idempotency_key);
  return with_retries(config_, idempotency_key.empty() ? Retry::kNever : Retry::kKeyed,
                      [&] { return impl_->http.Post(path.c_str(), headers, body, ct.c_str()); });
}
Response Client::patch(const std::string& path, const std::string& body, const std::string& ct) {
  return with_retries(config_, Retry::kYes, [&] { return impl_->http.Patch(path.c_str(), body, ct.c_str()); });
}
Response Client::del(const std::string& path) {
  return with_retries(config_, Retry::kYes, [&] { return impl_->http.Delete(path.c_str()); });
}
Response Client::post_multipart(const std::string& path, const std::vector<MultipartPart>& parts) {
  httplib::MultipartFormDataItems items;
  for (const auto& p : parts) items.push_back({p.name, p.content, p.filename, p.content_type});
  const std::string key = config_.idempotency_keys ? new_idempotency_key() : std::string();
  const auto headers = key_header(key);
  return with_retries(config_, key.empty() ? Retry::kNever : Retry::kKeyed, [&] { return impl_->http.Post(path.c_str(), headers, items); });
}

int Client::get_stream(const std::string& path, const std::function<bool(std::string_view)>& on_chunk,
                       std::string* error_body) {
  // A client of its own: the stream's read timeout is the longest silence allowed.
  httplib::Client h(config_.server);
  configure(h, config_, config_.stream_timeout);
  h.set_keep_alive(false);
  for (int attempt = 0;; ++attempt) {
    bool ok_status = false, got_data = false, stopped = false;
    std::string err;
    httplib::Headers headers{{"Accept", "text/event-stream"}};
    auto res = h.Get(
        path.c_str(), headers,
        [&](const httplib::Response& r) {
          ok_status = r.status >= 200 && r.status < 300;
          return true;
        },
        [&](const char* data, size_t n) {
          if (!ok_status) {
            err.append(data, n);
            return true;
          }
          got_data = true;
          if (!on_chunk(std::string_view(data, n))) {
            stopped = true;
            return false;
          }
          return true;
        });
    if (stopped) return 200;
    const bool last = attempt >= config_.max_retries;
    if (!res) {
      if (got_data) return 200;  // the stream ended by a drop after data: the caller re-reads the state
      if (last) throw UnreachableError(0, "unreachable", config_.server + ": " + httplib::to_string(res.error()));
      sleep_before_retry(config_, attempt, nullptr);
    } else if ((res->status == 429 || res->status == 503) && !last) {
      sleep_before_retry(config_, attempt, &res.value());
    } else {
      if (error_body) *error_body = err;
      return res->status;
    }
  }
}

void throw_if_error(const Response& r) {
  if (r.status >= 200 && r.status < 300) return;
  std::string type = "http_" + std::to_string(r.status), message = r.body;
  try {
    auto j = nlohmann::json::parse(r.body);
    type = j.at("error").at("type").get<std::string>();
    message = j.at("error").at("message").get<std::string>();
  } catch (const std::exception&) {
    // not an API error body: keep the status-derived type and the raw text
  }
  throw_client_error(r.status, type, message);
}

nlohmann::json Client::get_json(const std::string& path) {
  auto r = get(path);
  throw_if_error(r);
  return r.json();
}
nlohmann::json Client::post_json(const std::string& path, const nlohmann::json& body) {
  auto r = post(path, body.dump(), "application/json");
  throw_if_error(r);
  return r.json();
}
nlohmann::json Client::patch_json(const std::string& path, const nlohmann::json& body) {
  auto r = patch(path, body.dump(), "application/json");
  throw_if_error(r);
  return r.json();
}

}  // namespace olivia::client
