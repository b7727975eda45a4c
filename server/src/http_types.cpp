#include "olivia/server/http_types.hpp"

#include <algorithm>
#include <sstream>

namespace olivia::server {

const char* role_name(Role r) {
  switch (r) {
    case Role::kNone: return "none";
    case Role::kRobot: return "robot";
    case Role::kOperator: return "operator";
    case Role::kAdmin: return "admin";
  }
  return "none";
}

std::optional<Role> role_from_name(const std::string& s) {
  if (s == "robot") return Role::kRobot;
  if (s == "operator") return Role::kOperator;
  if (s == "admin") return Role::kAdmin;
  return std::nullopt;
}

std::string Request::header(const std::string& lower_name) const {
  auto it = headers.find(lower_name);
  return it == headers.end() ? std::string() : it->second;
}

std::optional<std::string> Request::query_param(const std::string& name) const {
  auto it = query.find(name);
  if (it == query.end()) return std::nullopt;
  return it->second;
}

const FormPart* Request::part(const std::string& name) const {
  for (const auto& p : parts) {
    if (p.name == name) return &p;
  }
  return nullptr;
}

Response Response::json(const nlohmann::json& j, int status) {
  Response r;
  r.status = status;
  r.body = j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  return r;
}

Response Response::text(std::string body, std::string content_type, int status) {
  Response r;
  r.status = status;
  r.body = std::move(body);
  r.content_type = std::move(content_type);
  return r;
}

HttpErrorInfo http_error_info(ErrorKind kind) {
  switch (kind) {
    case ErrorKind::kInvalidArgument: return {400, "invalid_request"};
    case ErrorKind::kCorrupt: return {400, "invalid_request"};
    case ErrorKind::kUnauthorized: return {401, "unauthorized"};
    case ErrorKind::kForbidden: return {403, "forbidden"};
    case ErrorKind::kNotFound: return {404, "not_found"};
    case ErrorKind::kConflict: return {409, "conflict"};
    case ErrorKind::kTooLarge: return {413, "payload_too_large"};
    case ErrorKind::kUnsupported: return {415, "unsupported_media_type"};
    case ErrorKind::kOverloaded: return {429, "overloaded"};
    case ErrorKind::kUnavailable: return {503, "overloaded"};
    case ErrorKind::kIo: return {500, "internal"};
    case ErrorKind::kInternal: return {500, "internal"};
  }
  return {500, "internal"};
}

static const char* type_for_status(int status) {
  switch (status) {
    case 400: return "invalid_request";
    case 401: return "unauthorized";
    case 403: return "forbidden";
    case 404: return "not_found";
    case 405: return "method_not_allowed";
    case 409: return "conflict";
    case 413: return "payload_too_large";
    case 414: return "invalid_request";
    case 415: return "unsupported_media_type";
    case 421: return "misdirected_request";
    case 429: return "overloaded";
    case 503: return "overloaded";
    case 507: return "insufficient_storage";
    default: return status >= 500 ? "internal" : "invalid_request";
  }
}

Response error_response(int status, const std::string& type, const std::string& message) {
  nlohmann::json j = {{"error", {{"code", status}, {"type", type.empty() ? type_for_status(status) : type},
                                 {"message", message}}}};
  auto r = Response::json(j, status);
  if (status == 429 || status == 503) r.headers.emplace_back("Retry-After", "1");
  return r;
}

Response error_response(ErrorKind kind, const std::string& message) {
  auto info = http_error_info(kind);
  if (info.status >= 500 && kind != ErrorKind::kUnavailable) {
    return error_response(500, "internal", "internal error");
  }
  return error_response(info.status, info.type, message);
}

Response error_response_for_exception(std::exception_ptr e, std::string* log_detail) {
  try {
    std::rethrow_exception(e);
  } catch (const Error& err) {
    if (log_detail) *log_detail = err.what();
    return error_response(err.kind(), err.what());
  } catch (const nlohmann::json::exception& err) {
    // A type or key error while reading a request body that slipped past validation.
    if (log_detail) *log_detail = err.what();
    return error_response(400, "invalid_request", "malformed JSON body");
  } catch (const std::bad_alloc&) {
    if (log_detail) *log_detail = "out of memory";
    return error_response(503, "overloaded", "out of memory, try again later");
  } catch (const std::exception& err) {
    if (log_detail) *log_detail = err.what();
  } catch (...) {
    if (log_detail) *log_detail = "unknown exception";
  }
  return error_response(500, "internal", "internal error");
}

void bad_request(const std::string& message) {
  throw HttpError(ErrorKind::kInvalidArgument, message);
}

// ---- Router -------------------------------------------------------------------

static std::vector<std::string> split_path(const std::string& path) {
  std::vector<std::string> parts;
  std::string cur;
  for (char c : path) {
    if (c == '/') {
      if (!cur.empty()) parts.push_back(cur);
      cur.clear();
    } else {
      cur.push_back(c);
    }
  }
  if (!cur.empty()) parts.push_back(cur);
  return parts;
}

void Router::add(Route r) { routes_.push_back(std::move(r)); }

Router::Match Router::match(const std::string& method, const std::string& path,
                            std::map<std::string, std::string>& params) const {
  Match m;
  const auto want = split_path(path);
  for (const auto& r : routes_) {
    const auto pat = split_path(r.pattern);
    if (pat.size() != want.size()) continue;
    std::map<std::string, std::string> captured;
    bool ok = true;
    for (std::size_t i = 0; i < pat.size() && ok; ++i) {
      const auto& p = pat[i];
      if (p.size() > 2 && p.front() == '{' && p.back() == '}') {
        captured[p.substr(1, p.size() - 2)] = want[i];
      } else {
        ok = p == want[i];
      }
    }
    if (!ok) continue;
    if (r.method == method || (method == "HEAD" && r.method == "GET")) {
      params = std::move(captured);
      m.route = &r;
      return m;
    }
    if (std::find(m.allowed.begin(), m.allowed.end(), r.method) == m.allowed.end()) {
      m.allowed.push_back(r.method);
    }
  }
  return m;
}

}  // namespace olivia::server
