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

}  // namespace olivia::server
