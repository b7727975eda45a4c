// Token checks: equality through the constant-time helper, every stored token found
// wherever it sits, near misses refused. Whether the time taken depends on where a token
// sits or where a wrong one differs is measured in bench/auth_bench.cpp (SECURITY.md).
#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <vector>

#include "olivia/server/auth.hpp"
#include "test_support.hpp"

namespace olivia::server {
namespace {

TEST(Auth, ConstantTimeEqualIsExactEquality) {
  const std::string a = sha256_hex("one"), b = sha256_hex("two");
  EXPECT_TRUE(constant_time_equal(a, a));
  EXPECT_TRUE(constant_time_equal(a, std::string(a)));
  EXPECT_FALSE(constant_time_equal(a, b));
  std::string first = a, last = a;
  first[0] = first[0] == '0' ? '1' : '0';
  last[63] = last[63] == '0' ? '1' : '0';
  EXPECT_FALSE(constant_time_equal(a, first));
  EXPECT_FALSE(constant_time_equal(a, last));
  EXPECT_FALSE(constant_time_equal(a, a.substr(0, 63)));
  EXPECT_FALSE(constant_time_equal(a, a + "0"));
  EXPECT_TRUE(constant_time_equal("", ""));
}

// Presented tokens are hashed before the comparison, so what is compared is always 64 hex
// digits, whatever the client sends.
TEST(Auth, PresentedTokensAreHashedToAFixedLength) {
  for (const std::string& t : std::vector<std::string>{"x", "olv_0123456789abcdef", std::string(5000, 'q')}) {
    EXPECT_EQ(sha256_hex(t).size(), 64u);
  }
  EXPECT_EQ(sha256_hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

TEST(Auth, EveryTokenIsFoundWhereverItSitsAndNearMissesAreNot) {
  olivia::test::TempDir dir;
  std::vector<std::string> tokens;
  {
    std::ofstream f(dir / "tokens");
    for (int i = 0; i < 64; ++i) {
      tokens.push_back("olv_token_" + std::to_string(1000 + i) + "_abcdefghijklmnop");
      f << (i % 3 == 0 ? "robot" : i % 3 == 1 ? "operator" : "admin") << " t" << i << " " << tokens.back() << "\n";
    }
  }
  TokenAuth auth(nullptr, (dir / "tokens").string());
  ASSERT_TRUE(auth.enabled());
  for (int i = 0; i < 64; ++i) {
    const auto who = auth.authenticate("Bearer " + tokens[static_cast<std::size_t>(i)]);
    ASSERT_TRUE(who) << i;
    EXPECT_EQ(who->name, std::string("t").append(std::to_string(i)));
    EXPECT_EQ(who->role, i % 3 == 0 ? Role::kRobot : i % 3 == 1 ? Role::kOperator : Role::kAdmin);
  }
  const std::string t = tokens[10];
  std::string first = t, last = t;
  first[0] = 'X';
  last.back() = 'X';
  for (const auto& bad : {first, last, t.substr(0, t.size() - 1), t + "p", t + " ", std::string()}) {
    EXPECT_FALSE(auth.authenticate("Bearer " + bad)) << bad;
  }
  EXPECT_FALSE(auth.authenticate(t));               // no scheme
  EXPECT_FALSE(auth.authenticate("Basic " + t));    // another scheme
  EXPECT_FALSE(auth.authenticate("bearer" + t));
}

}  // namespace
}  // namespace olivia::server
