#include "olivia/server/multipart.hpp"

#include <algorithm>
#include <cctype>

namespace olivia::server {

namespace {

[[noreturn]] void malformed(const std::string& why) {
  throw HttpError(ErrorKind::kInvalidArgument, "body: malformed multipart/form-data: " + why);
}

std::string lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

// The value of `key` among the ;-separated parameters of a header value ("" if absent).
// Quoted values may hold ; and escaped quotes.
std::optional<std::string> header_param(std::string_view value, std::string_view key) {
  std::size_t i = value.find(';');
  while (i != std::string_view::npos && i < value.size()) {
    ++i;
    while (i < value.size() && (value[i] == ' ' || value[i] == '\t')) ++i;
    const std::size_t eq = value.find('=', i);
    if (eq == std::string_view::npos) return std::nullopt;
    const std::string name = lower(trim(value.substr(i, eq - i)));
    std::size_t j = eq + 1;
    std::string v;
    if (j < value.size() && value[j] == '"') {
      ++j;
      while (j < value.size() && value[j] != '"') {
        if (value[j] == '\\' && j + 1 < value.size()) ++j;
        v.push_back(value[j++]);
      }
      if (j >= value.size()) return std::nullopt;  // unterminated quote
      ++j;
      i = value.find(';', j);
    } else {
      const std::size_t end = value.find(';', j);
      v = std::string(trim(value.substr(j, end == std::string_view::npos ? std::string_view::npos : end - j)));
      i = end;
    }
    if (name == key) return v;
  }
  return std::nullopt;
}

// After a delimiter: optional transport padding (spaces, tabs), then CRLF. Returns the
// position after the CRLF.
std::size_t after_delimiter_line(std::string_view body, std::size_t p) {
  while (p < body.size() && (body[p] == ' ' || body[p] == '\t')) ++p;
  if (body.substr(p, 2) != "\r\n") malformed("a boundary line is not followed by CRLF");
  return p + 2;
}

}  // namespace

std::optional<std::string> multipart_boundary(std::string_view content_type) {
  auto b = header_param(content_type, "boundary");
  if (!b || b->empty() || b->size() > 70) return std::nullopt;
  return b;
}

std::vector<FormPart> parse_multipart(std::string_view body, std::string_view boundary,
                                      const MultipartLimits& limits) {
  const std::string dash = "--" + std::string(boundary);
  const std::string delim = "\r\n" + dash;  // every delimiter but a first one at offset 0
  std::size_t p;
  if (body.substr(0, dash.size()) == dash) {
    p = dash.size();
  } else {
    const std::size_t first = body.find(delim);  // after a preamble
    if (first == std::string_view::npos) malformed("no boundary '" + std::string(boundary) + "' in the body");
    p = first + delim.size();
  }
  std::vector<FormPart> parts;
  for (;;) {
    // p is just after a delimiter: "--" closes the body (the epilogue, CRLF included, is optional).
    if (body.substr(p, 2) == "--") return parts;
    p = after_delimiter_line(body, p);
    if (parts.size() == limits.max_parts) malformed("more than " + std::to_string(limits.max_parts) + " parts");
    const std::size_t header_end = body.find("\r\n\r\n", p);
    const bool no_headers = body.substr(p, 2) == "\r\n";
    if (!no_headers && (header_end == std::string_view::npos || header_end - p > limits.max_part_header_bytes)) {
      malformed("part " + std::to_string(parts.size() + 1) + " has no end to its headers");
    }
    FormPart part;
    bool disposition = false;
    const std::size_t content_start = no_headers ? p + 2 : header_end + 4;
    for (std::size_t line = p; !no_headers && line < header_end;) {
      std::size_t eol = body.find("\r\n", line);
      if (eol == std::string_view::npos || eol > header_end) eol = header_end;
      const std::string_view h = body.substr(line, eol - line);
      line = eol + 2;
      const std::size_t colon = h.find(':');
      if (colon == std::string_view::npos) malformed("a part header without ':'");
      const std::string name = lower(trim(h.substr(0, colon)));
      const std::string_view value = trim(h.substr(colon + 1));
      if (name == "content-disposition") {
        if (lower(value.substr(0, value.find(';'))) != "form-data") malformed("a part that is not form-data");
        auto n = header_param(value, "name");
        if (!n) malformed("a part without a name");
        part.name = *n;
        part.filename = header_param(value, "filename").value_or("");
        disposition = true;
      } else if (name == "content-type") {
        part.content_type = std::string(value);
      }
    }
    if (!disposition) malformed("part " + std::to_string(parts.size() + 1) + " has no Content-Disposition");
    // The content ends at the CRLF that begins the next delimiter.
    const std::size_t next = body.find(delim, content_start);
    if (next == std::string_view::npos) malformed("the body ends without its closing boundary");
    part.content = std::string(body.substr(content_start, next - content_start));
    parts.push_back(std::move(part));
    p = next + delim.size();
  }
}

}  // namespace olivia::server
