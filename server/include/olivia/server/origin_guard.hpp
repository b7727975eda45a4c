// Loopback safety (issue 17, item 1): whether a request names this daemon in its Host,
// and, on a daemon without tokens, whether a browser sent it from another site.
// App::handle asks before routing, for every route; a refused request reaches no
// handler. SECURITY.md ("Browsers and a loopback daemon") says what holds and why.
//
//   Host, against DNS rebinding (a page on evil.example whose name is re-pointed at
//   127.0.0.1 sends "Host: evil.example:PORT" and reads the answers as its own): the
//   name must be 127.0.0.1, localhost or ::1, the --listen host, the address the
//   connection arrived on, or an --allowed-host; else 421 misdirected_request. Checked
//   always without tokens, with tokens under --check-host on. For the built-in names
//   any port is accepted (ssh -L and container port maps change the port, not the name,
//   and only the name is the attacker's); an --allowed-host "name:port" pins its port. A
//   request without Host (HTTP/1.0, in-process calls) passes: browsers always send one.
//
//   Cross-site, without tokens only (with tokens a page cannot attach the bearer token:
//   the console keeps it in its own origin's storage): Sec-Fetch-Site other than
//   same-origin or none, or an Origin whose scheme://host:port is not the request's own
//   Host, is 403 forbidden. Exception: a top-level navigation (GET or HEAD, Sec-Fetch-Mode
//   navigate, Sec-Fetch-Dest document), so that a link to the console from another page
//   opens it; it cannot change anything (GET routes only read) and the linking page
//   cannot read the answer.
#pragma once

#include <optional>
#include <string>

#include "olivia/server/config.hpp"
#include "olivia/server/http_types.hpp"

namespace olivia::server {

struct HostPort {
  std::string host;  // lower case, IPv6 without brackets, without a trailing dot
  int port = -1;     // -1: none given
};
// "name", "name:port", "[v6]" or "[v6]:port" (a Host header, an --allowed-host entry, an
// Origin's authority); nullopt when malformed.
std::optional<HostPort> parse_host_port(const std::string& text);

// Whether the Host header value `host` names this daemon (see above). `local_addr` is
// the address the connection arrived on ("" when unknown).
bool host_allowed(const std::string& host, const ServerConfig& c, const std::string& local_addr);

// The answer refusing `req` (421 or 403, the error JSON naming why), or nullopt when it
// may go on. `tokens_required` is the daemon's authentication mode (TokenAuth::enabled).
std::optional<Response> refuse_foreign_request(const Request& req, const ServerConfig& c, bool tokens_required);

}  // namespace olivia::server
