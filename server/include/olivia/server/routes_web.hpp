// The operator console's static files (web/): GET / answers web/index.html and
// GET /web/{file} one file of that folder. Public (role none): the page itself holds
// no data, every API call it makes carries the operator's bearer token.
// The folder is flat on purpose: one path segment, a strict file-name alphabet, and a
// final check that the resolved file lies inside the folder, so no request can climb
// out of it (../, %2e%2e, symlinks, NUL bytes: 400 or 404).
#pragma once

#include <filesystem>
#include <string>

namespace olivia::server {

class Router;

// Registers the two routes. An empty web_dir means the source tree's web/ (OLIVIA_WEB_DIR).
// A missing folder is not fatal: the routes answer 404 naming --web-dir.
void register_web_routes(Router& router, const std::filesystem::path& web_dir);

// The Content-Type for a file name, by extension; application/octet-stream if unknown.
std::string web_content_type(const std::string& filename);

// True for a name the console may serve: [A-Za-z0-9._-], 1..128 chars, not starting with '.'.
bool web_file_name_ok(const std::string& name);

}  // namespace olivia::server
