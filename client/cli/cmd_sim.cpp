// `olivia sim`: writes data sets from the synthetic world (generate) and draws a
// quick picture of a scenario (render). See sim/include/olivia/sim/dataset.hpp
// for the on-disk format.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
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

constexpr const char* kFooter =
    "generate rolls out N episodes (family i mod F, seed S + i / F, offset by split: val +1e6, test +2e6)\n"
    "with the expert driving, keeps K frames per episode, and writes DIR/manifest.jsonl,\n"
    "DIR/images/*.png and DIR/lidar/*.pcd (binary PCD). --count SAMPLES sets N = ceil(SAMPLES / K).\n"
    "The families default to the split's: train/val/test use the training families, heldout the\n"
    "held-out ones, all every family. Progress goes to stderr. Output is identical for any --threads.\n"
    "--driver (DAgger): PLANNER (e.g. model, with --model DIR) drives the robot in closed loop instead,\n"
    "the expert taking a replan over with probability B (default 0); every kept frame is labelled with\n"
    "the expert's plan from the state the driver reached.\n"
    "render draws the camera view beside a top-down view (people, motion, expert trajectory, LiDAR).\n"
    "Older forms: olivia sim --out DIR --families a,b ... (= generate; --families = --scenario),\n"
    "olivia sim --render FAMILY --seed S --png FILE.png (= render).";

struct Args {
  std::string out, png, scenario, split = "train", driver, model, controller, image_size = "160x120";
  double expert_mix = 0;
  int episodes = -1, count = -1, frames = 8, threads = 0, width = 160, height = 120;
  std::uint64_t seed = 0;
  double time = 3.0;
  bool render = false, no_lidar = false;
};

[[noreturn]] void sim_usage_error(const std::string& m) { usage_error(m + " (see olivia sim --help)"); }

// "WxH" with positive W and H; false otherwise.
bool parse_size(const std::string& v, int& w, int& h) {
  const auto x = v.find('x');
  if (x == std::string::npos) return false;
  return CLI::detail::lexical_cast(v.substr(0, x), w) && CLI::detail::lexical_cast(v.substr(x + 1), h) && w > 0 &&
         h > 0;
}

CLI::Validator image_size_check() {
  return CLI::Validator(
      [](std::string& v) {
        int w = 0, h = 0;
        return parse_size(v, w, h) ? std::string{} : "needs WxH, got '" + v + "'";
      },
      "", "WxH");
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
  if (a.out.empty()) sim_usage_error("generate needs --out DIR");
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
    sim_usage_error("--model and --controller need --driver");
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
  if (a.scenario.empty() || out.empty()) sim_usage_error("render needs --scenario NAME and --out FILE.png");
  if (!sim::is_family(a.scenario)) sim_usage_error("unknown family '" + a.scenario + "'");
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

void add_seed_and_size(CLI::App* sub, Args& a) {
  sub->add_option("--seed", a.seed, "base seed")->type_name("S");
  sub->add_option("--image-size", a.image_size, "camera image size")->check(image_size_check())->type_name("WxH");
}

// The flags of `sim generate`; also taken by `sim` itself (the older form).
void add_generate_options(CLI::App* sub, Args& a) {
  sub->add_option("--out", a.out, "the data set directory to write")->type_name("DIR");
  sub->add_option("--scenario,--families", a.scenario,
                  "scenario families: NAME[,NAME...], all, paper4, train or held_out (default: the split's)")
      ->type_name("NAME");
  sub->add_option("--split", a.split, "seed offset and default families")
      ->check(CLI::IsMember({"train", "val", "test", "heldout", "held_out", "novel", "all"}))
      ->type_name("SPLIT");
  sub->add_option("--episodes", a.episodes, "episodes to roll out (default 10)")
      ->check(CLI::Range(1, 100000000))
      ->default_str("")
      ->type_name("N");
  sub->add_option("--count", a.count, "samples wanted instead: N = ceil(SAMPLES / K)")
      ->check(CLI::Range(1, 1000000000))
      ->default_str("")
      ->type_name("SAMPLES");
  sub->add_option("--frames-per-episode", a.frames, "frames kept per episode")
      ->check(CLI::Range(1, 100000))
      ->type_name("K");
  add_seed_and_size(sub, a);
  sub->add_option("--threads", a.threads, "worker threads (0: one per core)")
      ->check(CLI::Range(0, 1024))
      ->type_name("T");
  sub->add_flag("--no-lidar", a.no_lidar, "write no LiDAR scans");
  sub->add_option("--driver", a.driver, "DAgger: this planner drives instead of the expert")->type_name("PLANNER");
  sub->add_option("--model", a.model, "the model directory of --driver model")
      ->check(existing_dir())
      ->type_name("DIR");
  sub->add_option("--controller", a.controller, "how --driver's plan is followed")
      ->check(CLI::IsMember({"follower", "nc"}))
      ->type_name("C");
  sub->add_option("--expert-mix", a.expert_mix, "probability that the expert takes a replan over from --driver")
      ->check(between(0, 1))
      ->type_name("B");
}

void add_render_options(CLI::App* sub, Args& a) {
  sub->add_option("--time", a.time, "the moment to draw, seconds into the episode")->check(at_least(0))->type_name("SECONDS");
}

int run_sim(Args a) {
  parse_size(a.image_size, a.width, a.height);
  return a.render ? run_render(a) : run_generate(a);
}

void setup(CLI::App& root) {
  auto a = std::make_shared<Args>();
  CLI::App* sim = root.add_subcommand(
      "sim", "synthetic world: generate data sets (manifest.jsonl, images/, lidar/), render a scenario");
  sim->footer(kFooter);  // before the subcommands: they inherit it

  CLI::App* gen = sim->add_subcommand("generate", "write a data set: manifest.jsonl, images/, lidar/");
  add_generate_options(gen, *a);
  gen->get_option("--out")->required();
  on_run(gen, [a] { return run_sim(*a); });

  CLI::App* render = sim->add_subcommand("render", "draw a scenario: the camera view beside a top-down view");
  render->add_option("--scenario", a->scenario, "the scenario family")->required()->type_name("NAME");
  render->add_option("--out", a->out, "the PNG to write")->required()->type_name("FILE.png");
  add_seed_and_size(render, *a);
  add_render_options(render, *a);
  on_run(render, [a] {
    a->render = true;
    return run_sim(*a);
  });

  CLI::App* families = sim->add_subcommand("families", "list the scenario families and their split");
  on_run(families, [] {
    for (const auto& f : sim::scenario_families())
      std::printf("%-32s %s\n", f.c_str(), sim::is_held_out(f) ? "heldout" : "train");
    return kExitOk;
  });

  // The older forms: `olivia sim --out DIR ...` generates, `olivia sim --render F --png P` renders.
  const std::string older = "older form (olivia sim --out DIR ... / olivia sim --render F --png P)";
  add_generate_options(sim, *a);
  add_render_options(sim, *a);
  sim->add_option("--render", a->scenario, "render this family (= sim render --scenario)")
      ->type_name("FAMILY")
      ->each([a](const std::string&) { a->render = true; });
  sim->add_option("--png", a->png, "the PNG of --render")->type_name("FILE.png");
  for (CLI::Option* o : sim->get_options())
    if (o != sim->get_help_ptr() && o != sim->get_help_all_ptr()) o->group(older);
  on_run(sim, [a] { return run_sim(*a); });
}

}  // namespace

OLIVIA_CLI_COMMAND("sim", setup);

}  // namespace olivia::cli
