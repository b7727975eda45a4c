// Differential harness for parse_json (server/src/json_parse.cpp): on any bytes it
// must give exactly what nlohmann::json::parse gives (the same value, or both
// malformed). The thresholds are lowered so that short inputs take the lifting path.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string_view>

#include "olivia/server/json_parse.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const auto want = nlohmann::json::parse(text.begin(), text.end(), nullptr, false);
  const auto got = olivia::server::parse_json(text, {/*min_body=*/0, /*min_string=*/2});
  if (want.is_discarded() != got.is_discarded() || (!want.is_discarded() && want != got)) {
    std::fprintf(stderr, "json_fuzz: parse_json differs from nlohmann on %zu bytes\n", size);
    std::abort();
  }
  return 0;
}
