// Token checks in constant time (SECURITY.md): the time to authenticate must not say
// where a matching token sits among the stored ones, nor how much of a wrong token is
// right. Each pair of benchmarks differs only in that; compare them within one run.
//
//   build/release/bench/auth_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <unistd.h>
#include <vector>

#include "olivia/server/auth.hpp"

namespace {

namespace srv = olivia::server;

// The helper on two 64-digit hashes: equal, or differing at the first or the last digit.
void BM_ConstantTimeEqual(benchmark::State& state) {
  const std::string a = srv::sha256_hex("token");
  std::string b = a;
  const auto where = state.range(0);
  if (where >= 0) b[static_cast<std::size_t>(where)] = b[static_cast<std::size_t>(where)] == '0' ? '1' : '0';
  for (auto _ : state) benchmark::DoNotOptimize(srv::constant_time_equal(a, b));
}
BENCHMARK(BM_ConstantTimeEqual)->ArgName("differs_at")->Arg(-1)->Arg(0)->Arg(63);

// A daemon with 64 tokens: the token presented is the first one, the last one, or unknown.
struct Tokens {
  std::vector<std::string> tokens;
  std::unique_ptr<srv::TokenAuth> auth;
  Tokens() {
    const auto path = std::filesystem::temp_directory_path() / ("olivia-auth-bench-" + std::to_string(::getpid()));
    {
      std::ofstream f(path);
      for (int i = 0; i < 64; ++i) {
        tokens.push_back("olv_bench_" + std::to_string(100000 + i) + "_0123456789abcdef");
        f << "robot r" << i << " " << tokens.back() << "\n";
      }
    }
    auth = std::make_unique<srv::TokenAuth>(nullptr, path.string());
    std::filesystem::remove(path);
  }
};

void BM_Authenticate(benchmark::State& state) {
  static const Tokens t;
  const auto which = state.range(0);
  const std::string header =
      "Bearer " + (which < 0 ? std::string("olv_bench_unknown_0123456789abcdef") : t.tokens[static_cast<std::size_t>(which)]);
  for (auto _ : state) benchmark::DoNotOptimize(t.auth->authenticate(header));
}
BENCHMARK(BM_Authenticate)->ArgName("token_index")->Arg(0)->Arg(63)->Arg(-1);

}  // namespace

BENCHMARK_MAIN();
