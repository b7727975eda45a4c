#include "olivia/server/origin_guard.hpp"

#include <algorithm>
#include <array>
#include <cctype>

namespace olivia::server {

namespace {

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char ch) { return static_cast<char>(std::tolower(ch)); });
  return s;
}

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return "";
  return s.substr(b, s.find_last_not_of(" \t") - b + 1);
}

bool name_char(char ch) {
  return std::isalnum(static_cast<unsigned char>(ch)) || ch == '-' || ch == '.' || ch == '_';
}
bool v6_char(char ch) { return std::isxdigit(static_cast<unsigned char>(ch)) || ch == ':' || ch == '.'; }

// A name as it is compared: lower case, IPv6 without brackets, no trailing dot, an
// IPv4-mapped IPv6 address as its IPv4 form (the connection's local address of a dual
// stack socket).
std::string normalized(std::string name) {
  name = lower(std::move(name));
  if (name.size() > 2 && name.front() == '[' && name.back() == ']') name = name.substr(1, name.size() - 2);
  if (name.size() > 1 && name.back() == '.') name.pop_back();
  if (name.rfind("::ffff:", 0) == 0 && name.find('.') != std::string::npos) name = name.substr(7);
  return name;
}

bool wildcard(const std::string& host) { return host.empty() || host == "0.0.0.0" || host == "::"; }

constexpr std::array<const char*, 3> kLoopbackNames = {"127.0.0.1", "localhost", "::1"};

std::string shown(const std::string& untrusted) {
  return untrusted.size() <= 100 ? untrusted : untrusted.substr(0, 100) + "...";
}

// A browser's top-level navigation: what a link or a typed address sends.
bool top_level_navigation(const Request& req) {
  if (req.method != "GET" && req.method != "HEAD") return false;
  if (lower(req.header("sec-fetch-mode")) != "navigate") return false;
  const auto dest = lower(req.header("sec-fetch-dest"));
  return dest.empty() || dest == "document";
}

// Whether `origin` ("scheme://host[:port]") is the origin the request's own Host names:
// the daemon's own page. Host and port are compared, not the scheme: the daemon cannot
// tell whether a TLS proxy is in front, and no other server can hold its host:port.
// Without a Host (in-process calls) the authority must be one of the daemon's names.
bool own_origin(const std::string& origin, const Request& req, const ServerConfig& c) {
  const auto sep = origin.find("://");
  if (sep == std::string::npos) return false;  // "null" (sandboxed frames, file:, data:) too
  const auto scheme = lower(origin.substr(0, sep));
  if (scheme != "http" && scheme != "https") return false;
  const auto authority = origin.substr(sep + 3);
  if (authority.find_first_of("/?#@") != std::string::npos) return false;
  const auto o = parse_host_port(authority);
  if (!o) return false;
  const int default_port = scheme == "https" ? 443 : 80;
  const auto host = req.header("host");
  if (host.empty()) return host_allowed(authority, c, req.local_addr);
  const auto h = parse_host_port(host);
  if (!h) return false;
  return o->host == h->host && (o->port < 0 ? default_port : o->port) == (h->port < 0 ? default_port : h->port);
}

}  // namespace

std::optional<HostPort> parse_host_port(const std::string& text) {
  const std::string s = trim(text);
  if (s.empty()) return std::nullopt;
  HostPort out;
  std::string port;
  if (s.front() == '[') {
    const auto close = s.find(']');
    if (close == std::string::npos || close == 1) return std::nullopt;
    out.host = s.substr(1, close - 1);
    if (!std::all_of(out.host.begin(), out.host.end(), v6_char)) return std::nullopt;
    const auto rest = s.substr(close + 1);
    if (!rest.empty() && rest.front() != ':') return std::nullopt;
    if (!rest.empty()) port = rest.substr(1);
  } else {
    const auto colon = s.find(':');
    if (colon != std::string::npos && s.find(':', colon + 1) != std::string::npos) return std::nullopt;  // bare IPv6
    out.host = s.substr(0, colon);
    if (colon != std::string::npos) port = s.substr(colon + 1);
    if (out.host.empty() || !std::all_of(out.host.begin(), out.host.end(), name_char)) return std::nullopt;
  }
  if (!port.empty()) {
    if (port.size() > 5 || !std::all_of(port.begin(), port.end(), [](unsigned char ch) { return std::isdigit(ch); })) {
      return std::nullopt;
    }
    out.port = std::stoi(port);
    if (out.port > 65535) return std::nullopt;
  }
  out.host = normalized(out.host);
  if (out.host.empty()) return std::nullopt;
  return out;
}

bool host_allowed(const std::string& host, const ServerConfig& c, const std::string& local_addr) {
  const auto h = parse_host_port(host);
  if (!h) return false;
  // The built-in names, any port: only the name is what a rebinding page controls.
  for (const char* name : kLoopbackNames) {
    if (h->host == name) return true;
  }
  if (!wildcard(c.host) && h->host == normalized(c.host)) return true;
  if (!local_addr.empty() && h->host == normalized(local_addr)) return true;
  for (const auto& entry : c.allowed_hosts) {
    const auto e = parse_host_port(entry);
    if (!e || e->host != h->host) continue;
    if (e->port < 0 || e->port == h->port) return true;
    if (h->port < 0 && (e->port == 80 || e->port == 443)) return true;  // the scheme's default port
  }
  return false;
}

std::optional<Response> refuse_foreign_request(const Request& req, const ServerConfig& c, bool tokens_required) {
  const auto host = req.header("host");
  if ((!tokens_required || c.check_host) && !host.empty() && !host_allowed(host, c, req.local_addr)) {
    return error_response(421, "misdirected_request",
                          "Host '" + shown(host) + "' is not a name of this daemon (127.0.0.1, localhost, [::1], the " +
                              "--listen address or an --allowed-host NAME); refused against DNS rebinding");
  }
  if (tokens_required) return std::nullopt;
  // Without tokens: a browser's request from another site is refused, whatever route.
  const auto site = lower(trim(req.header("sec-fetch-site")));
  if (!site.empty() && site != "same-origin" && site != "none" && !top_level_navigation(req)) {
    return error_response(403, "forbidden",
                          "cross-site request refused (Sec-Fetch-Site: " + shown(site) +
                              "): this daemon runs without tokens and answers browsers only from its own origin");
  }
  const auto origin = trim(req.header("origin"));
  if (!origin.empty() && !own_origin(origin, req, c)) {
    return error_response(403, "forbidden",
                          "cross-site request refused (Origin: " + shown(origin) +
                              "): this daemon runs without tokens and answers browsers only from its own origin");
  }
  return std::nullopt;
}

}  // namespace olivia::server
