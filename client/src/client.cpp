#include "olivia/client/client.hpp"

#include <httplib.h>

#include <algorithm>
#include <thread>

namespace olivia::client {

namespace {
ErrorKind kind_for_status(int status) {
  switch (status) {
    case 0: return ErrorKind::kUnavailable;
    case 400: return ErrorKind::kInvalidArgument;
    case 401: return ErrorKind::kUnauthorized;
    case 403: return ErrorKind::kForbidden;
    case 404: return ErrorKind::kNotFound;
    case 409: return ErrorKind::kConflict;
    case 413: return ErrorKind::kTooLarge;
    case 415: return ErrorKind::kUnsupported;
    case 429: return ErrorKind::kOverloaded;
    case 503: return ErrorKind::kUnavailable;
    default: return ErrorKind::kInternal;
  }
}
}  // namespace

ClientError::ClientError(int status, std::string type, const std::string& message)
    : Error(kind_for_status(status), message), status_(status), type_(std::move(type)) {}

nlohmann::json Response::json() const {
  try {
    return nlohmann::json::parse(body);
  } catch (const nlohmann::json::exception& e) {
    throw ClientError(status, "bad_response", std::string("server sent invalid JSON: ") + e.what());
  }
}

struct Client::Impl {
  httplib::Client http;
  explicit Impl(const std::string& server) : http(server) {}
};

Client::Client(ClientConfig config) : config_(std::move(config)) {
  impl_ = std::make_unique<Impl>(config_.server);
  auto& h = impl_->http;
  h.set_connection_timeout(config_.connect_timeout);
  h.set_read_timeout(config_.read_timeout);
  h.set_write_timeout(config_.read_timeout);
  h.set_keep_alive(true);
  if (!config_.token.empty()) h.set_bearer_token_auth(config_.token.c_str());
}

Client::~Client() = default;

namespace {
template <class Call>
Response with_retries(const ClientConfig& cfg, Call&& call) {
  auto delay = cfg.backoff;
  for (int attempt = 0;; ++attempt) {
    httplib::Result res = call();
    const bool last = attempt >= cfg.max_retries;
    if (!res) {
      if (last) {
        throw ClientError(0, "unreachable",
                          cfg.server + ": " + httplib::to_string(res.error()));
      }
    } else if ((res->status == 429 || res->status == 503) && !last) {
      auto wait = delay;
      if (res->has_header("Retry-After")) {
        try {
          auto s = std::stoi(res->get_header_value("Retry-After"));
          wait = std::max(wait, std::chrono::milliseconds(1000 * std::clamp(s, 0, 30)));
        } catch (...) {
        }
      }
      std::this_thread::sleep_for(wait);
      delay *= 2;
      continue;
    } else {
      Response r;
      r.status = res->status;
      r.content_type = res->get_header_value("Content-Type");
      r.body = std::move(res->body);
      return r;
    }
    std::this_thread::sleep_for(delay);
    delay *= 2;
  }
}
}  // namespace

Response Client::get(const std::string& path) {
  return with_retries(config_, [&] { return impl_->http.Get(path.c_str()); });
}
Response Client::post(const std::string& path, const std::string& body, const std::string& ct) {
  return with_retries(config_, [&] { return impl_->http.Post(path.c_str(), body, ct.c_str()); });
}
Response Client::patch(const std::string& path, const std::string& body, const std::string& ct) {
  return with_retries(config_, [&] { return impl_->http.Patch(path.c_str(), body, ct.c_str()); });
}
Response Client::del(const std::string& path) {
  return with_retries(config_, [&] { return impl_->http.Delete(path.c_str()); });
}

void throw_if_error(const Response& r) {
  if (r.status >= 200 && r.status < 300) return;
  std::string type = "http_" + std::to_string(r.status), message = r.body;
  try {
    auto j = nlohmann::json::parse(r.body);
    type = j.at("error").at("type").get<std::string>();
    message = j.at("error").at("message").get<std::string>();
  } catch (...) {
  }
  throw ClientError(r.status, type, message);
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
