// `olivia sim`: writes data sets from the synthetic world (generate) and draws a
// quick picture of a scenario (render). See sim/include/olivia/sim/dataset.hpp
// for the on-disk format.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "command.hpp"
#include "olivia/model/tensor.hpp"
#include "olivia/sim/camera.hpp"
#include "olivia/sim/dataset.hpp"
#include "olivia/sim/lidar.hpp"
#include "olivia/sim/scenarios.hpp"
#include "olivia/sim/teacher.hpp"
#include "olivia/sim/topdown.hpp"

namespace olivia::cli {
namespace {

constexpr const char* kUsage =
    "usage: olivia sim generate --out DIR [--scenario NAME[,NAME...]|all|paper4|train|held_out]\n"
    "                  [--split train|val|test|heldout|all] [--episodes N | --count SAMPLES]\n"
    "                  [--frames-per-episode K] [--seed S] [--image-size WxH] [--threads T] [--no-lidar]\n"
    "                  [--driver PLANNER [--model DIR] [--controller follower|nc] [--expert-mix B]]\n"
    "       olivia sim render --scenario NAME --seed S --out FILE.png [--time SECONDS] [--image-size WxH]\n"
    "       olivia sim --out DIR --families a,b|all ...      (same as generate; --families = --scenario)\n"
    "       olivia sim --render FAMILY --seed S --png FILE.png (same as render)\n"
    "       olivia sim families                                (list the scenario families and their split)\n\n"
    "generate rolls out N episodes (family i mod F, seed S + i / F, offset by split: val +1e6, test +2e6)\n"
    "with the expert driving, keeps K frames per episode (default 8), and writes DIR/manifest.jsonl,\n"
    "DIR/images/*.png and DIR/lidar/*.pcd (binary PCD). --count SAMPLES sets N = ceil(SAMPLES / K).\n"
    "The families default to the split's: train/val/test use the training families, heldout the\n"
    "held-out ones, all every family. Progress goes to stderr. Output is identical for any --threads.\n"
    "--driver (DAgger): PLANNER (e.g. model, with --model DIR) drives the robot in closed loop instead,\n"
    "the expert taking a replan over with probability B (default 0); every kept frame is labelled with\n"
    "the expert's plan from the state the driver reached.\n"
    "render draws the camera view beside a top-down view (people, motion, expert trajectory, LiDAR).";

struct Args {
  std::string out, png, scenario, split = "train", driver, model, controller;
  double expert_mix = 0;
  int episodes = -1, count = -1, frames = 8, threads = 0, width = 160, height = 120;
  std::uint64_t seed = 0;
  double time = 3.0;
  bool render = false, families = false, no_lidar = false;
};

[[noreturn]] void usage_error(const std::string& m) { throw Error(ErrorKind::kInvalidArgument, m + " (see olivia sim --help)"); }

int to_int(const std::string& flag, const std::string& v) {
  try {
    std::size_t used = 0;
    const long x = std::stol(v, &used);
    if (used != v.size()) throw std::invalid_argument(v);
    return static_cast<int>(x);
  } catch (const std::exception&) {
    usage_error(flag + " needs an integer, got '" + v + "'");
  }
}

Args parse(const std::vector<std::string>& argv) {
  Args a;
  std::size_t i = 0;
  if (!argv.empty() && argv[0] == "generate") ++i;
  else if (!argv.empty() && argv[0] == "render") a.render = true, ++i;
  else if (!argv.empty() && argv[0] == "families") a.families = true, ++i;
  for (; i < argv.size(); ++i) {
    const std::string& f = argv[i];
    auto value = [&]() -> const std::string& {
      if (i + 1 >= argv.size()) usage_error(f + " needs a value");
      return argv[++i];
    };
    if (f == "--out") a.out = value();
    else if (f == "--png") a.png = value();
    else if (f == "--scenario" || f == "--families") a.scenario = value();
    else if (f == "--render") a.render = true, a.scenario = value();
    else if (f == "--split") a.split = value();
    else if (f == "--episodes") a.episodes = to_int(f, value());
    else if (f == "--count") a.count = to_int(f, value());
    else if (f == "--frames-per-episode") a.frames = to_int(f, value());
    else if (f == "--threads") a.threads = to_int(f, value());
    else if (f == "--seed") a.seed = static_cast<std::uint64_t>(to_int(f, value()));
    else if (f == "--time") a.time = std::stod(value());
    else if (f == "--driver") a.driver = value();
    else if (f == "--model") a.model = value();
    else if (f == "--controller") a.controller = value();
    else if (f == "--expert-mix") {
      const std::string v = value();
      try {
        std::size_t used = 0;
        a.expert_mix = std::stod(v, &used);
        if (used != v.size()) throw std::invalid_argument(v);
      } catch (const std::exception&) {
        usage_error("--expert-mix needs a number in [0, 1], got '" + v + "'");
      }
    }
    else if (f == "--no-lidar") a.no_lidar = true;
    else if (f == "--image-size") {
      const std::string v = value();
      const auto x = v.find('x');
      if (x == std::string::npos) usage_error("--image-size needs WxH, got '" + v + "'");
      a.width = to_int(f, v.substr(0, x));
      a.height = to_int(f, v.substr(x + 1));
    } else usage_error("unknown option '" + f + "'");
  }
  return a;
}

std::vector<std::string> split_list(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    if (item.empty()) continue;
    for (const auto& f : sim::expand_families(item)) out.push_back(f);
  }
  return out;
}

std::string duration(double s) {
  char buf[32];
  if (!std::isfinite(s) || s < 0) return "?";
  if (s < 60) std::snprintf(buf, sizeof buf, "%.0fs", s);
  else if (s < 3600) std::snprintf(buf, sizeof buf, "%dm%02ds", int(s) / 60, int(s) % 60);
  else std::snprintf(buf, sizeof buf, "%dh%02dm", int(s) / 3600, (int(s) % 3600) / 60);
  return buf;
}

int run_generate(const Args& a) {
  if (a.out.empty()) usage_error("generate needs --out DIR");
  sim::DatasetConfig c;
  c.out = a.out;
  c.split = sim::parse_dataset_split(a.split);
  if (!a.scenario.empty() && a.scenario != "all") c.families = split_list(a.scenario);
  if (a.scenario == "all") c.families = c.split == sim::DatasetSplit::kHeldOut ? std::vector<std::string>{} : sim::scenario_families();
  c.frames_per_episode = a.frames;
  c.episodes = a.episodes > 0 ? a.episodes : (a.count > 0 ? (a.count + a.frames - 1) / a.frames : 10);
  c.seed = a.seed;
  c.threads = a.threads;
  c.write_lidar = !a.no_lidar;
  c.camera.width = a.width;
  c.camera.height = a.height;
  c.driver = a.driver;
  if (!a.model.empty()) c.driver_options["model"] = a.model;
  if (!a.controller.empty()) c.driver_options["controller"] = a.controller;
  c.expert_mix = a.expert_mix;
  if (a.driver.empty() && (!a.model.empty() || !a.controller.empty()))
    usage_error("--model and --controller need --driver");
  c.validate();
  if (!c.driver.empty()) {
    sim::make_planner(c.driver, c.driver_options);  // a bad name or model fails now
    // Episodes run on their own threads: a model driver's matrix products stay on the
    // calling thread (an OpenMP team per worker oversubscribes the cores: measured 10x
    // slower on 2 cores, DECISIONS.md "Training").
    model::set_num_threads(1);
  }

  sim::DatasetProgress progress;
  progress.episodes_total = c.episodes;
  std::atomic<bool> done{false};
  const auto t0 = std::chrono::steady_clock::now();
  std::thread bar([&] {
    while (!done.load()) {
      const int e = progress.episodes_done.load(), s = progress.samples_done.load();
      const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const double rate = el > 0 ? s / el : 0;
      const double eta = e > 0 ? el * (c.episodes - e) / e : NAN;
      const int width = 28, fill = c.episodes > 0 ? width * e / c.episodes : 0;
      std::fprintf(stderr, "\r[%s%s] %d/%d episodes, %d samples, %.1f samples/s, ETA %s   ",
                   std::string(static_cast<std::size_t>(fill), '=').c_str(),
                   std::string(static_cast<std::size_t>(width - fill), ' ').c_str(), e, c.episodes, s, rate,
                   duration(eta).c_str());
      std::fflush(stderr);
      for (int i = 0; i < 5 && !done.load(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  });
  sim::DatasetSummary summary;
  try {
    summary = sim::generate_dataset(c, &progress);
  } catch (...) {
    done = true;
    bar.join();
    std::fprintf(stderr, "\n");
    throw;
  }
  done = true;
  bar.join();
  std::fprintf(stderr, "\n");
  std::printf("wrote %d samples from %d episodes to %s in %.1f s (%.1f samples/s)\n", summary.samples,
              summary.episodes, a.out.c_str(), summary.seconds, summary.samples / std::max(1e-9, summary.seconds));
  return kExitOk;
}

int run_render(const Args& a) {
  const std::string out = !a.png.empty() ? a.png : a.out;
  if (a.scenario.empty() || out.empty()) usage_error("render needs --scenario NAME and --out FILE.png");
  if (!sim::is_family(a.scenario)) usage_error("unknown family '" + a.scenario + "'");
  const auto frames = sim::rollout_episode(a.scenario, a.seed, 100000);
  if (frames.empty()) throw Error(ErrorKind::kInternal, "the episode has no frames");
  const sim::EpisodeFrame* best = &frames.front();
  for (const auto& f : frames)
    if (std::abs(f.scene.time - a.time) < std::abs(best->scene.time - a.time)) best = &f;
  sim::CameraConfig cam;
  cam.width = a.width;
  cam.height = a.height;
  const auto view = sim::render_camera(best->scene, cam);
  const auto cloud = sim::simulate_lidar(best->scene, {}, sim::lidar_seed(best->scene));
  sim::TopDownConfig td;
  td.size_px = cam.height;
  const auto top = sim::render_topdown(best->scene, &best->expert, &cloud, td);
  const std::string png = sim::encode_png(sim::hconcat({view, top}));
  std::ofstream f(out, std::ios::binary);
  f.write(png.data(), static_cast<std::streamsize>(png.size()));
  if (!f) throw Error(ErrorKind::kIo, "cannot write " + out);
  const auto captions = sim::make_captions(best->scene, best->action, a.seed);
  std::printf("%s seed %llu at t = %.1f s: action %s\n  long: %s\n  short: %s\nwrote %s\n", a.scenario.c_str(),
              static_cast<unsigned long long>(a.seed), best->scene.time, std::string(sim::action_name(best->action)).c_str(),
              captions.long_text.c_str(), captions.short_text.c_str(), out.c_str());
  return kExitOk;
}

int run_sim(const std::vector<std::string>& argv) {
  const Args a = parse(argv);
  if (a.families) {
    for (const auto& f : sim::scenario_families())
      std::printf("%-32s %s\n", f.c_str(), sim::is_held_out(f) ? "heldout" : "train");
    return kExitOk;
  }
  return a.render ? run_render(a) : run_generate(a);
}

}  // namespace

OLIVIA_CLI_COMMAND("sim", "synthetic world: generate data sets (manifest.jsonl, images/, lidar/), render a scenario",
                   kUsage, run_sim);

}  // namespace olivia::cli
