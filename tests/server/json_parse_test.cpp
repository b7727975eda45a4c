// parse_json lifts long strings out before nlohmann parses the rest: it must give
// exactly nlohmann's value (or both malformed) on every input, long strings or not.
#include <gtest/gtest.h>

#include <random>
#include <string>
#include <vector>

#include "olivia/server/json_parse.hpp"

namespace olivia::server {
namespace {

using nlohmann::json;

void expect_same(const std::string& text, const JsonLiftOptions& opt) {
  const auto want = json::parse(text, nullptr, false);
  const auto got = parse_json(text, opt);
  ASSERT_EQ(got.is_discarded(), want.is_discarded()) << text.substr(0, 300);
  if (!want.is_discarded()) {
    EXPECT_EQ(got, want) << text.substr(0, 300);
  }
}

void expect_same_both_ways(const std::string& text) {
  expect_same(text, {});
  expect_same(text, {0, 1});  // everything takes the lifting path
}

std::string long_b64(std::size_t n, unsigned seed) {
  static const char* a = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::mt19937 rng(seed);
  std::string s(n, 'A');
  for (auto& c : s) c = a[rng() % 64];
  return s;
}

TEST(JsonParse, PlanBodiesComeOutWhole) {
  const auto img = long_b64(40000, 1), pcd = long_b64(90000, 2);
  const std::string body = R"({"image": ")" + img + R"(", "lidar": {"format": "pcd", "data": ")" + pcd +
                           R"("}, "goal": {"x": 1.5, "y": -2, "phi": 0.25}, "robot_id": "r1", "store": false})";
  const auto j = parse_json(body);
  ASSERT_FALSE(j.is_discarded());
  EXPECT_EQ(j["image"], img);
  EXPECT_EQ(j["lidar"]["data"], pcd);
  EXPECT_EQ(j["goal"]["y"], -2);
  expect_same_both_ways(body);
}

TEST(JsonParse, EscapesKeysAndNonAsciiGoThroughNlohmann) {
  const auto big = long_b64(5000, 3);
  const std::vector<std::string> texts = {
      R"({"a": ")" + big + R"(\"tail", "b": 1})",          // an escaped quote inside a long string
      R"({"a": ")" + big + R"(\\", "b": ")" + big + R"("})",  // an escaped backslash just before the end
      R"({")" + big + R"(": ")" + big + R"("})",           // a long key
      R"({")" + big + "\"\t\r\n :  1}",                     // a long key, whitespace before ':'
      R"([")" + big + "caf\xc3\xa9\"]",                     // UTF-8 in a long string
      R"([")" + big + "\xff\"]",                            // invalid UTF-8: malformed both ways
      "[\"" + big + "\x01\"]",                              // a raw control character: malformed
      R"([")" + big + R"(\u0041"])",                       // a \u escape
      R"([")" + big,                                       // unterminated
      R"([")" + big + R"(" ")" + big + R"("])",             // a missing comma
      R"([")" + big + R"(",])",                            // a trailing comma
      std::string(3000, '[') + R"(")" + big + R"(")" + std::string(3000, ']'),  // deep nesting
      R"({"a": [")" + big + R"(", ")" + big + R"(", {"b": ")" + big + R"("}]})",
      R"({"a": "short", "b": ")" + big + R"("} trailing)",
      "  \n" + std::string("\"") + big + "\"  ",            // a bare string
  };
  for (const auto& t : texts) expect_same_both_ways(t);
}

// A short string that spells a placeholder is left alone: the tag is random per call.
TEST(JsonParse, APlaceholderLookalikeStaysAString) {
  const auto big = long_b64(5000, 4);
  const std::string text = R"({"a": ")" + big + R"(", "b": "\u0001olivia-lifted-0-0", "c": "\u0001olivia-lifted-"})";
  expect_same_both_ways(text);
}

// Random JSON-ish texts built from fragments, valid and not.
TEST(JsonParse, RandomTextsMatchNlohmann) {
  const std::vector<std::string> frags = {"{", "}", "[", "]", ",", ":", " ", "\"", "\\", "\\\"", "\\\\", "\\u00e9",
                                          "1", "-0.5e3", "true", "null", "\"k\"", "\"k\":", "\xc3\xa9", "\n"};
  std::mt19937 rng(20261213);
  for (int trial = 0; trial < 3000; ++trial) {
    std::string t;
    const int parts = static_cast<int>(rng() % 12);
    for (int i = 0; i < parts; ++i) {
      if (rng() % 4 == 0) {
        t += '"';
        t += long_b64(1 + rng() % 40, static_cast<unsigned>(trial * 31 + i));
        t += '"';
      } else {
        t += frags[rng() % frags.size()];
      }
    }
    expect_same(t, {0, 1});
    expect_same(t, {0, 8});
  }
}

}  // namespace
}  // namespace olivia::server
