// The whole plan pipeline (decode -> SCIE -> D_T top-1 -> TPN -> TSM -> PID) for
// the lite model, in process on one thread: a 128 px PNG and 20,000 LiDAR points.
// Model: $OLIVIA_MODEL or model/default (relative to the working directory).
// Per-stage means (ms) are reported as counters; results go in BENCHMARKS.md
// ("## Plan pipeline").
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdlib>
#include <random>

#include "olivia/model/pipeline.hpp"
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
}  // namespace

BENCHMARK_MAIN();
