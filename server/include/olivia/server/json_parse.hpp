// JSON request bodies with large strings, parsed fast.
//
// Plan and embed bodies are ~100 KB of base64 inside a few hundred bytes of JSON, and
// nlohmann's lexer reads strings one character at a time (about 1 ms for a plan body
// on this project's machine, a fifth of a plan's CPU). parse_json() finds the long
// plain strings first with memchr, parses the rest with nlohmann and puts the strings
// back: the same value as nlohmann::json::parse, for every input (tests/server/
// json_parse_test.cpp, and the json fuzz harness compares the two on arbitrary bytes).
#pragma once

#include <cstddef>
#include <nlohmann/json.hpp>
#include <string_view>

namespace olivia::server {

struct JsonLiftOptions {
  std::size_t min_body = 4096;   // shorter texts go straight to nlohmann
  std::size_t min_string = 512;  // strings at least this long are lifted out
};

// nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false): a discarded
// value on malformed input. Only printable-ASCII strings without escapes that are
// values (not keys) are lifted; everything else goes through nlohmann unchanged.
nlohmann::json parse_json(std::string_view text, const JsonLiftOptions& opt = {});

// What a request's JSON may hold. nlohmann parses iteratively but dumps and copies
// recursively (50,000 nested arrays overflow the stack in dump), and a value costs
// ~30x its text in memory: both are bounded before anything is parsed.
struct JsonLimits {
  std::size_t max_depth = 64;             // nested arrays and objects
  std::size_t max_elements = 1'500'000;   // values (a 200k-point LiDAR array is 800k)
};
// "" when `text` is within the limits, else the problem ("nested deeper than 64 levels").
// One linear pass (strings skipped with memchr); malformed text is left to the parser.
std::string json_limits_problem(std::string_view text, const JsonLimits& limits = {});

}  // namespace olivia::server
