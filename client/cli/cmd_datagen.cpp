// `olivia datagen`: writes a training data set (D_SC = D_TPN frames) in the
// on-disk format of ARCHITECTURE.md (manifest.jsonl, images/, lidar/) through the
// sim public API only (world, expert, camera, LiDAR, teacher): the expert drives
// each episode in closed loop and every `--stride` world steps a frame is taken.
// A stand-in until `olivia sim` writes data sets; the reader (cmd_train) reads
// either.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "command.hpp"
#include "olivia/model/error.hpp"
#include "olivia/model/lidar_io.hpp"
#include "olivia/sim/camera.hpp"
#include "olivia/sim/expert.hpp"
#include "olivia/sim/harness.hpp"
#include "olivia/sim/lidar.hpp"
#include "olivia/sim/scenarios.hpp"
#include "olivia/sim/teacher.hpp"

namespace olivia::cli {
namespace {

struct DatagenArgs {
  std::string out;
  std::string scenario = "train";
  unsigned long long seeds = 40;      // seeds 0..N-1 per family
  unsigned long long seed_offset = 0;
  int stride = 10;                    // world steps (0.1 s) between frames
  double val_fraction = 0.1;          // the last seeds of each family
  int jobs = 2;
};

nlohmann::json trajectory_json(const sim::Trajectory& t) {
  nlohmann::json a = nlohmann::json::array();
  for (const auto& p : t) a.push_back({p.x, p.y, p.phi});
  return a;
}

std::vector<nlohmann::json> episode_frames(const std::string& family, unsigned long long seed,
                                           const DatagenArgs& a, const std::string& split) {
  std::vector<nlohmann::json> rows;
  auto planner = sim::make_planner("expert");
  const std::filesystem::path out(a.out);
  int step = 0, frame = 0;
  sim::HarnessConfig hc;
  hc.compare_with_expert = false;
  sim::run_episode(family, seed, *planner, hc, [&](const sim::World& w, const sim::PlannerOutput&) {
    if (step++ % a.stride != 0) return;
    const sim::Scene& sc = w.scene();
    const sim::ExpertPlan plan = sim::expert_plan(w);
    const std::string id = family + "-" + std::to_string(seed) + "-" + std::to_string(frame);
    const std::string img = "images/" + id + ".png", lid = "lidar/" + id + ".pcd";
    const sim::RgbImage rgb = sim::render_camera(sc);
    {
      std::ofstream f(out / img, std::ios::binary);
      const std::string png = sim::encode_png(rgb);
      f.write(png.data(), static_cast<std::streamsize>(png.size()));
    }
    model::write_pcd(out / lid, sim::simulate_lidar(sc, {}, sim::lidar_seed(sc)));
    const sim::Vec2 g = sim::world_to_robot(sc.robot.pose, sc.goal);
    const sim::Captions cap =
        sim::make_captions(sc, plan.action, seed * 1000003ULL + static_cast<unsigned long long>(frame));
    rows.push_back({{"id", id},
                    {"scenario", family},
                    {"seed", seed},
                    {"frame", frame},
                    {"time", sc.time},
                    {"split", split},
                    {"image", img},
                    {"lidar", lid},
                    {"goal", {g.x(), g.y(), std::atan2(g.y(), g.x())}},
                    {"expert", trajectory_json(plan.trajectory)},
                    {"action", std::string(sim::action_name(plan.action))},
                    {"caption_long", cap.long_text},
                    {"caption_short", cap.short_text},
                    {"robot_v", sc.robot.v},
                    {"robot_omega", sc.robot.omega}});
    ++frame;
  });
  return rows;
}

int run_datagen(const std::vector<std::string>& args) {
  DatagenArgs a;
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& k = args[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= args.size()) throw Error(ErrorKind::kInvalidArgument, k + " needs a value");
      return args[++i];
    };
    if (k == "--out") a.out = value();
    else if (k == "--scenario") a.scenario = value();
    else if (k == "--seeds") a.seeds = std::stoull(value());
    else if (k == "--seed-offset") a.seed_offset = std::stoull(value());
    else if (k == "--stride") a.stride = std::max(1, std::stoi(value()));
    else if (k == "--val-fraction") a.val_fraction = std::stod(value());
    else if (k == "--jobs") a.jobs = std::max(1, std::stoi(value()));
    else throw Error(ErrorKind::kInvalidArgument, "unknown flag " + k);
  }
  if (a.out.empty()) throw Error(ErrorKind::kInvalidArgument, "--out is required");
  std::filesystem::create_directories(std::filesystem::path(a.out) / "images");
  std::filesystem::create_directories(std::filesystem::path(a.out) / "lidar");
  struct Job {
    std::string family;
    unsigned long long seed;
    std::string split;
  };
  std::vector<Job> jobs;
  const auto n_val = static_cast<unsigned long long>(std::ceil(a.val_fraction * static_cast<double>(a.seeds)));
  for (const auto& f : sim::expand_families(a.scenario))
    for (unsigned long long s = 0; s < a.seeds; ++s)
      jobs.push_back({f, a.seed_offset + s, s + n_val >= a.seeds ? "val" : "train"});
  std::vector<std::vector<nlohmann::json>> results(jobs.size());
  std::atomic<std::size_t> next{0}, done{0};
  std::mutex err_mu;
  std::string error;
  auto worker = [&]() {
    for (std::size_t j; (j = next++) < jobs.size();) {
      try {
        results[j] = episode_frames(jobs[j].family, jobs[j].seed, a, jobs[j].split);
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(err_mu);
        error = jobs[j].family + "/" + std::to_string(jobs[j].seed) + ": " + e.what();
      }
      const std::size_t d = ++done;
      std::lock_guard<std::mutex> lock(err_mu);
      std::cerr << "\rdatagen " << d << "/" << jobs.size() << " episodes" << std::flush;
    }
  };
  std::vector<std::thread> ts;
  for (int t = 0; t < a.jobs; ++t) ts.emplace_back(worker);
  for (auto& t : ts) t.join();
  std::cerr << "\n";
  if (!error.empty()) throw Error(ErrorKind::kInternal, "datagen: " + error);
  std::ofstream m(std::filesystem::path(a.out) / "manifest.jsonl");
  std::size_t n = 0;
  for (const auto& r : results)
    for (const auto& row : r) {
      m << row.dump() << "\n";
      ++n;
    }
  std::cerr << "datagen: " << n << " samples in " << a.out << "\n";
  return kExitOk;
}

}  // namespace

OLIVIA_CLI_COMMAND("datagen", "write a training data set (manifest.jsonl, images/, lidar/) from the synthetic world",
                   "olivia datagen --out DIR [--scenario train|FAMILY|paper4|all] [--seeds N]\n"
                   "               [--seed-offset S] [--stride STEPS] [--val-fraction F] [--jobs J]\n"
                   "The expert drives each (family, seed) episode; a frame every STEPS world steps\n"
                   "(0.1 s each). The last ceil(F*N) seeds of each family are the validation split.",
                   run_datagen);

}  // namespace olivia::cli
