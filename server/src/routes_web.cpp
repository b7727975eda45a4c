#include "olivia/server/routes_web.hpp"

#include <chrono>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "olivia/server/http_types.hpp"
#include "olivia/server/log.hpp"

namespace olivia::server {

namespace fs = std::filesystem;

namespace {

std::string extension_of(const std::string& name) {
  auto dot = name.rfind('.');
  if (dot == std::string::npos) return "";
  std::string ext = name.substr(dot + 1);
  for (auto& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

// The content security policy of the console: nothing from outside the daemon.
constexpr const char* kCsp =
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; "
    "connect-src 'self' blob:; object-src 'none'; base-uri 'none'; frame-ancestors 'none'; form-action 'self'";

Response serve_file(const fs::path& dir, const std::string& name, const Request& req) {
  if (!web_file_name_ok(name)) {
    return error_response(400, "invalid_request", "web: '" + name + "' is not a console file name");
  }
  std::error_code ec;
  const fs::path root = fs::weakly_canonical(dir, ec);
  if (ec || !fs::is_directory(root, ec)) {
    return error_response(404, "not_found",
                          "the web console is not installed: " + dir.string() + " is not a folder (--web-dir)");
  }
  const fs::path file = fs::weakly_canonical(root / name, ec);
  // The resolved file must sit directly in the folder (a symlink pointing out is refused).
  if (ec || file.parent_path() != root || !fs::is_regular_file(file, ec)) {
    return error_response(404, "not_found", "no console file " + name);
  }
  const auto size = fs::file_size(file, ec);
  const auto mtime = fs::last_write_time(file, ec);
  if (ec) return error_response(404, "not_found", "no console file " + name);
  const auto ticks = static_cast<unsigned long long>(mtime.time_since_epoch().count());
  char etag[64];
  std::snprintf(etag, sizeof etag, "\"%llx-%llx\"", static_cast<unsigned long long>(size), ticks);

  Response res;
  if (req.header("if-none-match") == etag) {
    res.status = 304;
    res.content_type = web_content_type(name);
  } else {
    std::ifstream in(file, std::ios::binary);
    std::ostringstream os;
    os << in.rdbuf();
    if (!in && !in.eof()) return error_response(404, "not_found", "console file " + name + " is unreadable");
    res = Response::text(os.str(), web_content_type(name));
  }
  res.headers.emplace_back("ETag", etag);
  res.headers.emplace_back("Cache-Control", "no-cache");  // revalidate: a new build shows at once
  if (extension_of(name) == "html") {
    res.headers.emplace_back("Content-Security-Policy", kCsp);
    res.headers.emplace_back("X-Frame-Options", "DENY");
    res.headers.emplace_back("Referrer-Policy", "no-referrer");
  }
  return res;
}

}  // namespace

bool web_file_name_ok(const std::string& name) {
  if (name.empty() || name.size() > 128 || name.front() == '.') return false;
  for (unsigned char c : name) {
    if (!(std::isalnum(c) || c == '.' || c == '_' || c == '-')) return false;
  }
  return true;
}

std::string web_content_type(const std::string& filename) {
  const std::string ext = extension_of(filename);
  if (ext == "html" || ext == "htm") return "text/html; charset=utf-8";
  if (ext == "js" || ext == "mjs") return "text/javascript; charset=utf-8";
  if (ext == "css") return "text/css; charset=utf-8";
  if (ext == "json" || ext == "map") return "application/json";
  if (ext == "svg") return "image/svg+xml";
  if (ext == "png") return "image/png";
  if (ext == "jpg" || ext == "jpeg") return "image/jpeg";
  if (ext == "ico") return "image/x-icon";
  if (ext == "webp") return "image/webp";
  if (ext == "woff2") return "font/woff2";
  if (ext == "txt" || ext == "md") return "text/plain; charset=utf-8";
  return "application/octet-stream";
}

void register_web_routes(Router& router, const fs::path& web_dir) {
  const fs::path dir = web_dir.empty() ? fs::path(OLIVIA_WEB_DIR) : web_dir;
  std::error_code ec;
  if (!fs::is_regular_file(dir / "index.html", ec)) {
    log_warn("web console not found; / will answer 404", {{"web_dir", dir.string()}});
  }
  router.add({"GET", "/", Role::kNone, "web", [dir](Request& req) {
                   return serve_file(dir, "index.html", req);
                 }});
  router.add({"GET", "/web/{file}", Role::kNone, "web", [dir](Request& req) {
                   return serve_file(dir, req.path_params["file"], req);
                 }});
}

}  // namespace olivia::server
