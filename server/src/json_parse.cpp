#include "olivia/server/json_parse.hpp"

#include <cstdint>
#include <cstring>
#include <random>
#include <string>
#include <vector>

namespace olivia::server {

namespace {

// No control character, no byte >= 0x80: such a string needs no UTF-8 validation and
// reads the same raw as through the lexer. Branch-free, so the compiler vectorizes it.
bool printable_ascii(const char* p, std::size_t n) {
  unsigned bad = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const auto c = static_cast<unsigned char>(p[i]);
    bad |= static_cast<unsigned>(c < 0x20) | static_cast<unsigned>(c >= 0x80);
  }
  return bad == 0;
}

bool json_space(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }

// Replaces every string value that starts with `prefix` (and then a decimal index)
// by blobs[index]. Iterative: a body may nest arrays thousands deep.
void restore(nlohmann::json& root, const std::string& prefix, const std::vector<std::string_view>& blobs) {
  std::vector<nlohmann::json*> stack{&root};
  while (!stack.empty()) {
    nlohmann::json* j = stack.back();
    stack.pop_back();
    if (j->is_string()) {
      auto& s = j->get_ref<std::string&>();
      if (s.size() <= prefix.size() || s.compare(0, prefix.size(), prefix) != 0) continue;
      std::size_t idx = 0;
      bool digits = true;
      for (std::size_t i = prefix.size(); i < s.size(); ++i) {
        if (s[i] < '0' || s[i] > '9') {
          digits = false;
          break;
        }
        idx = idx * 10 + static_cast<std::size_t>(s[i] - '0');
        if (idx >= blobs.size()) break;
      }
      if (digits && idx < blobs.size()) s.assign(blobs[idx]);
    } else if (j->is_structured()) {
      for (auto& v : *j) stack.push_back(&v);
    }
  }
}

}  // namespace

std::string json_limits_problem(std::string_view text, const JsonLimits& limits) {
  const char* t = text.data();
  const std::size_t n = text.size();
  std::size_t depth = 0, elements = 0;
  bool value_open = false;  // inside a scalar token (number, true, false, null)
  for (std::size_t i = 0; i < n; ++i) {
    const char c = t[i];
    switch (c) {
      case '"': {
        ++elements;  // a key or a string value: each costs a node
        value_open = false;
        std::size_t j = i + 1;
        for (;;) {  // to the closing quote, skipping escaped characters
          const auto* q = static_cast<const char*>(std::memchr(t + j, '"', n - j));
          if (!q) return "";  // unterminated: the parser reports it
          const std::size_t k = static_cast<std::size_t>(q - t);
          std::size_t backslashes = 0;  // escapes directly before the quote, after the opening one
          while (k - backslashes - 1 > i && t[k - backslashes - 1] == '\\') ++backslashes;
          j = k + 1;
          if (backslashes % 2 == 0) break;
        }
        i = j - 1;
        break;
      }
      case '[':
      case '{':
        ++elements;
        value_open = false;
        if (++depth > limits.max_depth) {
          return "nested deeper than " + std::to_string(limits.max_depth) + " levels";
        }
        break;
      case ']':
      case '}':
        value_open = false;
        if (depth > 0) --depth;
        break;
      case ',':
      case ':':
      case ' ':
      case '\t':
      case '\n':
      case '\r':
        value_open = false;
        break;
      default:
        if (!value_open) ++elements;
        value_open = true;
        break;
    }
    if (elements > limits.max_elements) {
      return "more than " + std::to_string(limits.max_elements) + " values";
    }
  }
  return "";
}

nlohmann::json parse_json(std::string_view text, const JsonLiftOptions& opt) {
  if (text.size() < opt.min_body) return nlohmann::json::parse(text.begin(), text.end(), nullptr, false);
  const char* t = text.data();
  const std::size_t n = text.size();
  std::vector<std::string_view> blobs;
  std::string rest;  // the text with each lifted string replaced by a placeholder
  std::string tag;   // the placeholder's escaped form, before the index
  std::size_t copied = 0, p = 0;
  while (p < n) {
    // Outside strings no token holds '"': the next one opens a string.
    const auto* q = static_cast<const char*>(std::memchr(t + p, '"', n - p));
    if (!q) break;
    const std::size_t open = static_cast<std::size_t>(q - t);
    std::size_t i = open + 1, close = n, quote = n;
    bool escaped = false;
    // Both searches only move forward: linear even in a string of escapes.
    while (i < n) {
      if (quote == n || quote < i) {
        const auto* e = static_cast<const char*>(std::memchr(t + i, '"', n - i));
        if (!e) break;
        quote = static_cast<std::size_t>(e - t);
      }
      const auto* b = static_cast<const char*>(std::memchr(t + i, '\\', quote - i));
      if (!b) {
        close = quote;
        break;
      }
      escaped = true;
      i = static_cast<std::size_t>(b - t) + 2;  // the escaped character may be that '"'
    }
    if (close == n) break;  // unterminated: nlohmann reports it
    p = close + 1;
    const std::size_t len = close - open - 1;
    if (escaped || len < opt.min_string) continue;
    std::size_t k = p;
    while (k < n && json_space(t[k])) ++k;
    if (k < n && t[k] == ':') continue;  // an object key
    if (!printable_ascii(t + open + 1, len)) continue;
    if (tag.empty()) {
      thread_local std::mt19937_64 rng{std::random_device{}()};
      // A per-call random name: a client cannot send a string that restore() mistakes
      // for a placeholder.
      tag = "\\u0001olivia-lifted-" + std::to_string(rng()) + "-";
      rest.reserve(1024);
    }
    rest.append(t + copied, open - copied);
    rest += '"';
    rest += tag;
    rest += std::to_string(blobs.size());
    rest += '"';
    copied = close + 1;
    blobs.emplace_back(t + open + 1, len);
  }
  if (blobs.empty()) return nlohmann::json::parse(text.begin(), text.end(), nullptr, false);
  rest.append(t + copied, n - copied);
  auto j = nlohmann::json::parse(rest, nullptr, false);
  if (j.is_discarded()) return j;
  restore(j, "\x01" + tag.substr(6), blobs);
  return j;
}

}  // namespace olivia::server
