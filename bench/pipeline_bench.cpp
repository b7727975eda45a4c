// The whole plan pipeline (decode -> SCIE -> D_T top-1 -> TPN -> TSM -> PID) for
// the lite model, in process on one thread: a 128 px PNG and 20,000 LiDAR points.
// Model: $OLIVIA_MODEL or model/default (relative to the working directory).
// Per-stage means (ms) are reported as counters; results go in BENCHMARKS.md
// ("## Plan pipeline").
// BM_PlanFrame: the same plan with camera frames as robots send them (a 160x120 sim PNG,
// 640x480 and 1920x1080 JPEG at quality 90) and LiDAR of 16, 64 and 128 beams (20k, 130k
// and 260k points) decoded from xyz_f32 bytes inside the timed loop, as the daemon does.
// Compare the CPU column of the rows of one run (issue 15: 1080p + 130k <= 2x the first).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <random>

#include "camera_frames.hpp"
#include "olivia/model/lidar_io.hpp"
#include "olivia/model/pipeline.hpp"
#include "olivia/model/preprocess.hpp"
#include "olivia/sim/camera.hpp"
#include "olivia/sim/lidar.hpp"
#include "olivia/sim/scenarios.hpp"

namespace om = olivia::model;
namespace sim = olivia::sim;

namespace {
struct Inputs {
  std::string png;
  om::PointCloud cloud;
};
Inputs make_inputs() {
  const sim::World w = sim::make_world("narrow_hallway", 3);
  sim::CameraConfig cc;
  cc.width = 128;
  cc.height = 128;
  Inputs in;
  in.png = sim::encode_png(sim::render_camera(w.scene(), cc));
  sim::LidarConfig lc;
  lc.beams = 32;
  lc.azimuth_resolution_deg = 0.5;
  in.cloud = sim::simulate_lidar(w.scene(), lc, 1);
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-8, 8);
  while (in.cloud.size() < 20000) in.cloud.push_back({u(rng), u(rng), 0.5f});
  in.cloud.resize(20000);
  return in;
}

// Latency percentiles of single plans, from every timed iteration of one run.
double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5);
  return v[std::min(i, v.size() - 1)];
}

void BM_Plan(benchmark::State& state) {
  om::set_num_threads(1);
  const char* dir = std::getenv("OLIVIA_MODEL");
  const auto p = om::Pipeline::load(dir ? dir : "model/default");
  const Inputs in = make_inputs();
  om::PlanRequest req;
  req.image_bytes = reinterpret_cast<const std::uint8_t*>(in.png.data());
  req.image_size = in.png.size();
  req.lidar = &in.cloud;
  req.goal = {6, 0.5f, 0};
  om::PlanTimings sum;
  std::vector<double> totals;
  for (auto _ : state) {
    const om::PlanResult r = p->plan(req);
    benchmark::DoNotOptimize(r.selected);
    sum.decode += r.timings.decode;
    sum.image_encoder += r.timings.image_encoder;
    sum.retrieve += r.timings.retrieve;
    sum.tpn += r.timings.tpn;
    sum.tsm += r.timings.tsm;
    sum.total += r.timings.total;
    totals.push_back(r.timings.total);
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["decode_ms"] = sum.decode / n;
  state.counters["image_encoder_ms"] = sum.image_encoder / n;
  state.counters["retrieve_ms"] = sum.retrieve / n;
  state.counters["tpn_ms"] = sum.tpn / n;
  state.counters["tsm_ms"] = sum.tsm / n;
  state.counters["total_ms"] = sum.total / n;
  state.counters["p50_ms"] = percentile(totals, 0.50);
  state.counters["p99_ms"] = percentile(totals, 0.99);
  state.counters["bank"] = static_cast<double>(p->bank().size());
}
BENCHMARK(BM_Plan)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(3.0);
// The frames and clouds come from bench/camera_frames.hpp (shared with make_frames, the
// many-robots load run's bodies).

// full_decode: the image decoded at full size first (om::decode_image, as the daemon did
// before issue 15), then planned from the pixels; the baseline the reduced decode beats.
void BM_PlanFrame(benchmark::State& state, int width, int height, bool jpeg, int beams,
                  std::size_t points, bool full_decode = false, double noise_sigma = 0) {
  om::set_num_threads(1);
  const char* dir = std::getenv("OLIVIA_MODEL");
  const auto p = om::Pipeline::load(dir ? dir : "model/default");
  const olivia::bench::CameraFrame in =
      olivia::bench::make_camera_frame(width, height, jpeg, beams, points, noise_sigma);
  om::LidarDecodeOptions lo;
  lo.max_points = 300'000;
  om::PlanRequest req;
  req.image_bytes = reinterpret_cast<const std::uint8_t*>(in.image.data());
  req.image_size = in.image.size();
  req.goal = {6, 0.5f, 0};
  double lidar_decode = 0, decode = 0, encoder = 0, tpn = 0, total = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    const om::PointCloud cloud = om::decode_xyz_f32(in.lidar_xyz, lo);
    lidar_decode +=
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    req.lidar = &cloud;
    om::RgbImage pixels;
    const auto t1 = std::chrono::steady_clock::now();
    if (full_decode) {
      pixels = om::decode_image(req.image_bytes, req.image_size);
      req.image = &pixels;
    }
    const double full_decode_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t1).count();
    const om::PlanResult r = p->plan(req);
    decode += full_decode_ms;
    total += full_decode_ms;
    benchmark::DoNotOptimize(r.selected);
    decode += r.timings.decode;
    encoder += r.timings.image_encoder;
    tpn += r.timings.tpn;
    total += r.timings.total;
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["image_kb"] = static_cast<double>(in.image.size()) / 1024.0;
  state.counters["points"] = static_cast<double>(points);
  state.counters["lidar_decode_ms"] = lidar_decode / n;
  state.counters["image_decode_ms"] = decode / n;  // decode + resize/crop + normalise
  state.counters["image_encoder_ms"] = encoder / n;
  state.counters["tpn_ms"] = tpn / n;  // includes the voxelisation
  state.counters["plan_total_ms"] = total / n;
}
BENCHMARK_CAPTURE(BM_PlanFrame, sim_160x120_png_20k, 160, 120, false, 16, 20'000)
    ->Unit(benchmark::kMillisecond)->MinTime(3.0);
BENCHMARK_CAPTURE(BM_PlanFrame, jpeg_640x480_20k, 640, 480, true, 16, 20'000)
    ->Unit(benchmark::kMillisecond)->MinTime(3.0);
BENCHMARK_CAPTURE(BM_PlanFrame, jpeg_1920x1080_130k, 1920, 1080, true, 64, 130'000)
    ->Unit(benchmark::kMillisecond)->MinTime(3.0);
BENCHMARK_CAPTURE(BM_PlanFrame, jpeg_1920x1080_130k_full_decode, 1920, 1080, true, 64, 130'000,
                  true)
    ->Unit(benchmark::kMillisecond)->MinTime(3.0);
// Sensor noise of 6 grey levels (the sim's default is 1.5): a JPEG of a real camera's
// size in bytes, so more entropy decoding, which the reduced read does not skip.
BENCHMARK_CAPTURE(BM_PlanFrame, jpeg_1920x1080_130k_noise6, 1920, 1080, true, 64, 130'000, false,
                  6.0)
    ->Unit(benchmark::kMillisecond)->MinTime(3.0);
BENCHMARK_CAPTURE(BM_PlanFrame, jpeg_1920x1080_260k, 1920, 1080, true, 128, 260'000)
    ->Unit(benchmark::kMillisecond)->MinTime(3.0);
}  // namespace

BENCHMARK_MAIN();
