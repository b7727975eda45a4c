// SC-CLIP encoder speed (Google Benchmark). Reports GFLOP/s of the encoders next to
// a plain Eigen matrix product of the encoder's main GEMM shape, in the same run.
//   build/<dir>/bench/encoders_bench --benchmark_min_time=1
// The PyTorch comparison is bench/encoders_torch.py; results go in BENCHMARKS.md.
#include <benchmark/benchmark.h>

#include <memory>
#include <random>
#include <vector>

#include "olivia/model/clip.hpp"

namespace om = olivia::model;

namespace {

// Multiply-adds x 2 of one image encoder forward (matrix products only).
double image_flops(const om::ClipConfig& c, int batch) {
  const double g2 = static_cast<double>(c.grid()) * c.grid(), l = g2 + 1, w = c.vision_width;
  const double n = batch * l, p = 3.0 * c.vision_patch_size * c.vision_patch_size;
  return 2.0 * batch * g2 * p * w + c.vision_layers * (24.0 * n * w * w + 4.0 * batch * l * l * w) +
         2.0 * batch * w * c.embed_dim;
}
double text_flops(const om::ClipConfig& c, int batch, int len) {
  const double w = c.text_width, n = static_cast<double>(batch) * len;
  return c.text_layers * (24.0 * n * w * w + 4.0 * batch * len * static_cast<double>(len) * w) +
         2.0 * batch * w * c.embed_dim;
}

std::shared_ptr<om::ClipModel> model_for(const std::string& name) {
  static std::shared_ptr<om::ClipModel> lite, vitb;
  auto& m = name == "lite" ? lite : vitb;
  if (!m) m = om::ClipModel::random(om::ClipConfig::preset(name), 1);
  return m;
}

std::vector<float> images_for(const om::ClipConfig& c, int batch) {
  std::mt19937 rng(3);
  std::normal_distribution<float> nd;
  std::vector<float> v(static_cast<size_t>(batch) * 3 * c.image_resolution * c.image_resolution);
  for (auto& x : v) x = nd(rng);
  return v;
}

void BM_EigenGemm(benchmark::State& state) {
  // (M, K) x (K, N)^T as a Linear layer: M = rows (B*L), K = N = width
  const int m = static_cast<int>(state.range(0)), k = static_cast<int>(state.range(1));
  const int threads = static_cast<int>(state.range(2));
  om::set_num_threads(threads);
  om::Mat x = om::Mat::Random(m, k), w = om::Mat::Random(k, k), y(m, k);
  for (auto _ : state) {
    y.noalias() = x * w.transpose();
    benchmark::DoNotOptimize(y.data());
  }
  state.counters["GFLOP/s"] =
      benchmark::Counter(2.0 * m * k * k * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

void BM_ImageEncoder(benchmark::State& state, const std::string& name) {
  const int batch = static_cast<int>(state.range(0)), threads = static_cast<int>(state.range(1));
  om::set_num_threads(threads);
  const auto m = model_for(name);
  const auto imgs = images_for(m->config(), batch);
  for (auto _ : state) benchmark::DoNotOptimize(m->visual.encode(imgs, batch).data());
  state.counters["GFLOP/s"] = benchmark::Counter(image_flops(m->config(), batch) * 1e-9,
                                                 benchmark::Counter::kIsIterationInvariantRate);
}

void BM_TextEncoder(benchmark::State& state, const std::string& name) {
  const int batch = static_cast<int>(state.range(0)), threads = static_cast<int>(state.range(1));
  const int len = static_cast<int>(state.range(2));
  om::set_num_threads(threads);
  const auto m = model_for(name);
  const auto& c = m->config();
  std::vector<std::vector<int32_t>> toks(batch);
  for (auto& row : toks) {
    row.push_back(c.vocab_size - 2);
    for (int i = 0; i < len - 2; ++i) row.push_back(1 + i % (c.vocab_size - 3));
    row.push_back(c.vocab_size - 1);
  }
  for (auto _ : state) benchmark::DoNotOptimize(m->text.encode(toks).data());
  state.counters["GFLOP/s"] = benchmark::Counter(text_flops(c, batch, len) * 1e-9,
                                                 benchmark::Counter::kIsIterationInvariantRate);
}

}  // namespace

// lite at batch 1, one thread
BENCHMARK_CAPTURE(BM_ImageEncoder, lite, std::string("lite"))->Args({1, 1})->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_TextEncoder, lite, std::string("lite"))->Args({1, 1, 77})->Unit(benchmark::kMillisecond);
// ViT-B/16 at batch 8, two threads, and the plain GEMM of its Linear shape (8*197 x 768 x 768)
BENCHMARK(BM_EigenGemm)->Args({8 * 197, 768, 2})->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_ImageEncoder, vitb16, std::string("vitb16"))
    ->Args({8, 2})
    ->Iterations(3)
    ->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
