// The HTTP seam: handlers take a plain Request and return a Response, so they are
// tested without sockets. Only server/src/http_server.cpp includes httplib.
#pragma once

#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "olivia/base/error.hpp"

namespace olivia::server {

enum class Role { kNone = 0, kRobot = 1, kOperator = 2, kAdmin = 3 };
const char* role_name(Role r);
std::optional<Role> role_from_name(const std::string& s);

// One part of a multipart/form-data body.
struct FormPart {
  std::string name, filename, content_type, content;
};

struct Request {
  std::string method;  // "GET", "POST", ...
  std::string path;    // without the query string
  std::multimap<std::string, std::string> query;
  std::multimap<std::string, std::string> headers;  // lower-case names
  std::string body;
  std::vector<FormPart> parts;  // multipart/form-data bodies, already split
  std::map<std::string, std::string> path_params;   // {id} etc., filled by the router
  std::string remote_addr;
  std::string local_addr;  // the address the connection arrived on ("" when not over a socket)
  std::string request_id;
  Role role = Role::kNone;  // set by authentication
  std::string actor = "anonymous";  // token name for audit logs

  std::string header(const std::string& lower_name) const;
  std::optional<std::string> query_param(const std::string& name) const;
  const FormPart* part(const std::string& name) const;
  bool is_multipart() const { return header("content-type").rfind("multipart/form-data", 0) == 0; }
};

struct Response {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
  // For server-sent events: when set, the HTTP layer streams chunks from it until it returns false.
  std::function<bool(std::string& chunk)> stream;

  static Response json(const nlohmann::json& j, int status = 200);
  static Response text(std::string body, std::string content_type, int status = 200);
};

// The error JSON of API.md: {"error": {"code", "type", "message"}}, status = code.
// The one table from ErrorKind to HTTP status and type lives in errors.cpp.
struct HttpErrorInfo {
  int status;
  const char* type;
};
HttpErrorInfo http_error_info(ErrorKind kind);
Response error_response(int status, const std::string& type, const std::string& message);
Response error_response(ErrorKind kind, const std::string& message);
// Maps any exception to an error Response; internal errors get a generic message.
Response error_response_for_exception(std::exception_ptr e, std::string* log_detail);

// An error a handler throws to answer with a status and a message naming the field.
class HttpError : public Error {
 public:
  using Error::Error;
};
[[noreturn]] void bad_request(const std::string& message);

using Handler = std::function<Response(Request&)>;

struct Route {
  std::string method;
  std::string pattern;  // "/v1/images/{id}" ; a segment "{name}" captures one path segment
  Role role;            // least role allowed
  std::string name;     // metrics label, e.g. "plan"
  Handler handler;
};

class Router {
 public:
  void add(Route r);
  struct Match {
    const Route* route = nullptr;
    std::vector<std::string> allowed;  // methods allowed on a known path (for 405)
  };
  // Finds the route for method+path and fills path_params.
  Match match(const std::string& method, const std::string& path,
              std::map<std::string, std::string>& params) const;
  const std::vector<Route>& routes() const { return routes_; }

 private:
  std::vector<Route> routes_;
};

}  // namespace olivia::server
