// Data set generation and the manifest reader (dataset.hpp).
#include "olivia/sim/dataset.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "olivia/base/file_io.hpp"
#include "olivia/model/lidar_io.hpp"
#include "olivia/sim/expert.hpp"
#include "olivia/sim/rng.hpp"
#include "olivia/sim/route.hpp"
#include "olivia/sim/scenarios.hpp"
#include "olivia/sim/world.hpp"

namespace olivia::sim {
namespace {

double wrap(double a) { return std::atan2(std::sin(a), std::cos(a)); }

std::string padded(long v, int width) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%0*ld", width, v);
  return buf;
}

std::uint64_t split_offset(DatasetSplit s) {
  switch (s) {
    case DatasetSplit::kVal: return 1000000;
    case DatasetSplit::kTest: return 2000000;
    default: return 0;
  }
}

// One candidate frame: the scene now, labelled with the expert's plan from it.
EpisodeFrame labelled_frame(const World& world, const ExpertPlan& plan) {
  EpisodeFrame f;
  f.scene = world.scene();
  f.expert = plan.trajectory;
  f.action = plan.action;
  f.goal = goal_in_robot_frame(world.scene().robot.pose, world.scene().goal, world.info().route);
  return f;
}

// K frames evenly spread over an episode's candidates, numbered 0..K-1.
std::vector<EpisodeFrame> keep_evenly(std::vector<EpisodeFrame> candidates, int frames_per_episode) {
  std::vector<EpisodeFrame> out;
  const int n = static_cast<int>(candidates.size());
  const int k = std::min(frames_per_episode, n);
  for (int i = 0; i < k; ++i) {
    const int idx = static_cast<int>((i + 0.5) * n / k);
    EpisodeFrame f = std::move(candidates[static_cast<std::size_t>(idx)]);
    f.frame = i;
    out.push_back(std::move(f));
  }
  return out;
}

void write_bytes(const std::filesystem::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) throw SimError(ErrorKind::kIo, "dataset: cannot write " + p.string());
}

[[noreturn]] void corrupt(const std::string& what) { throw SimError(ErrorKind::kCorrupt, "manifest: " + what); }

}  // namespace

nlohmann::json sample_to_json(const Sample& s) {
  nlohmann::json j;
  j["id"] = s.id;
  j["scenario"] = s.scenario;
  j["seed"] = s.seed;
  j["split"] = s.split;
  j["image"] = s.image;
  j["lidar"] = s.lidar;
  j["goal"] = {s.goal[0], s.goal[1], s.goal[2]};
  nlohmann::json e = nlohmann::json::array();
  for (const auto& p : s.expert) e.push_back({p.x, p.y, p.phi});
  j["expert"] = e;
  j["action"] = s.action;
  j["caption_long"] = s.caption_long;
  j["caption_short"] = s.caption_short;
  if (s.episode >= 0) j["episode"] = s.episode;
  if (s.frame >= 0) j["frame"] = s.frame;
  j["time"] = s.time;
  if (s.k_star) j["k_star"] = *s.k_star;
  return j;
}

Sample sample_from_json(const nlohmann::json& j) {
  if (!j.is_object()) corrupt("a line is not a JSON object");
  auto str = [&](const char* k, bool required) -> std::string {
    if (!j.contains(k)) {
      if (required) corrupt(std::string("missing key '") + k + "'");
      return "";
    }
    if (!j[k].is_string()) corrupt(std::string("'") + k + "' must be a string");
    return j[k].get<std::string>();
  };
  auto triple = [&](const nlohmann::json& v, const std::string& name) {
    if (!v.is_array() || v.size() != 3 || !v[0].is_number() || !v[1].is_number() || !v[2].is_number())
      corrupt("'" + name + "' must be [x, y, phi]");
    return std::array<double, 3>{v[0].get<double>(), v[1].get<double>(), v[2].get<double>()};
  };
  Sample s;
  s.id = str("id", true);
  s.scenario = str("scenario", false);
  if (j.contains("seed")) {
    if (!j["seed"].is_number_unsigned() && !j["seed"].is_number_integer()) corrupt("'seed' must be an integer");
    s.seed = j["seed"].get<std::uint64_t>();
  }
  s.split = str("split", false);
  s.image = str("image", true);
  s.lidar = str("lidar", false);
  if (j.contains("goal")) s.goal = triple(j["goal"], "goal");
  if (j.contains("expert")) {
    const auto& e = j["expert"];
    if (!e.is_array() || e.size() != 11) corrupt("'expert' must hold 11 poses");
    for (std::size_t i = 0; i < 11; ++i) {
      const auto p = triple(e[i], "expert[" + std::to_string(i) + "]");
      s.expert[i] = {p[0], p[1], p[2]};
    }
  }
  s.action = str("action", false);
  if (!s.action.empty()) {
    try {
      action_from_name(s.action);
    } catch (const SimError&) {
      corrupt("unknown action '" + s.action + "'");
    }
  }
  s.caption_long = str("caption_long", false);
  s.caption_short = str("caption_short", false);
  if (j.contains("episode") && j["episode"].is_number_integer()) s.episode = j["episode"].get<int>();
  if (j.contains("frame") && j["frame"].is_number_integer()) s.frame = j["frame"].get<int>();
  if (j.contains("time") && j["time"].is_number()) s.time = j["time"].get<double>();
  if (j.contains("k_star")) {
    if (!j["k_star"].is_number_integer()) corrupt("'k_star' must be an integer");
    s.k_star = j["k_star"].get<int>();
  }
  return s;
}

std::vector<Sample> read_manifest(const std::filesystem::path& dir, bool check_files) {
  const auto path = dir / "manifest.jsonl";
  std::ifstream in(path);
  if (!in) throw SimError(ErrorKind::kNotFound, "manifest: cannot open " + path.string());
  std::vector<Sample> out;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty() || line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const auto j = nlohmann::json::parse(line, nullptr, false);
    if (j.is_discarded()) throw SimError(ErrorKind::kCorrupt, "manifest line " + std::to_string(n) + ": not valid JSON");
    try {
      out.push_back(sample_from_json(j));
    } catch (const SimError& e) {
      throw SimError(ErrorKind::kCorrupt, "manifest line " + std::to_string(n) + ": " + (e.what() + 10));
    }
    const Sample& s = out.back();
    if (check_files) {
      if (!std::filesystem::exists(dir / s.image))
        throw SimError(ErrorKind::kCorrupt, "manifest line " + std::to_string(n) + ": missing image " + s.image);
      if (!s.lidar.empty() && !std::filesystem::exists(dir / s.lidar))
        throw SimError(ErrorKind::kCorrupt, "manifest line " + std::to_string(n) + ": missing lidar " + s.lidar);
    }
  }
  return out;
}

DatasetSplit parse_dataset_split(const std::string& name) {
  if (name == "train") return DatasetSplit::kTrain;
  if (name == "val") return DatasetSplit::kVal;
  if (name == "test") return DatasetSplit::kTest;
  if (name == "heldout" || name == "held_out" || name == "novel") return DatasetSplit::kHeldOut;
  if (name == "all") return DatasetSplit::kAll;
  throw SimError(ErrorKind::kInvalidArgument, "unknown split '" + name + "' (train, val, test, heldout, all)");
}

const char* dataset_split_name(DatasetSplit s) {
  switch (s) {
    case DatasetSplit::kTrain: return "train";
    case DatasetSplit::kVal: return "val";
    case DatasetSplit::kTest: return "test";
    case DatasetSplit::kHeldOut: return "heldout";
    case DatasetSplit::kAll: return "all";
  }
  return "train";
}

void DatasetConfig::validate() const {
  std::string bad;
  if (out.empty()) bad += " out (a directory)";
  if (episodes < 1) bad += " episodes (>= 1)";
  if (frames_per_episode < 1 || frames_per_episode > 1000) bad += " frames_per_episode (1..1000)";
  if (threads < 0) bad += " threads (>= 0)";
  if (!(plan_dt > 0.05 && plan_dt <= 2)) bad += " plan_dt (0.05..2 s)";
  for (const auto& f : families)
    if (!is_family(f)) bad += " families ('" + f + "' is not a family)";
  if (!(expert_mix >= 0 && expert_mix <= 1)) bad += " expert_mix (0..1)";
  if (driver.empty() && expert_mix != 0) bad += " expert_mix (needs a driver)";
  if (!bad.empty()) throw SimError(ErrorKind::kInvalidArgument, "dataset config: bad" + bad);
  camera.validate();
  lidar.validate();
}

std::vector<EpisodeFrame> rollout_episode(const std::string& family, std::uint64_t seed, int frames_per_episode,
                                          double plan_dt) {
  World world = make_world(family, seed);
  const int substeps = std::max(1, static_cast<int>(std::lround(plan_dt / world.dt())));
  const double time_limit = world.info().time_limit;
  const double tol = world.info().goal_tolerance;
  std::vector<EpisodeFrame> candidates;
  ExpertPlan prev;
  bool have_prev = false;
  ExpertConfig ecfg;
  ecfg.dt = plan_dt;
  while (world.time() < time_limit) {
    const Robot robot = world.scene().robot;
    const Vec2 pos{robot.pose.x, robot.pose.y};
    if ((world.scene().goal - pos).norm() < tol) break;
    const ExpertPlan plan = expert_plan(world, ecfg, have_prev ? &prev : nullptr);
    candidates.push_back(labelled_frame(world, plan));
    // The robot tracks the plan exactly, pose by pose, between world steps.
    for (int k = 1; k <= substeps; ++k) {
      const double t = static_cast<double>(k) / substeps;  // fraction of the first interval
      const Pose2 a = plan.trajectory[0], b = plan.trajectory[1];
      const Vec2 p = robot_to_world(robot.pose, {a.x + t * (b.x - a.x), a.y + t * (b.y - a.y)});
      Robot r = robot;
      r.pose = {p.x(), p.y(), wrap(robot.pose.phi + a.phi + t * wrap(b.phi - a.phi))};
      r.v = plan.v;
      r.omega = plan.omega;
      world.set_robot(r);
      world.step();
    }
    prev = plan;
    have_prev = true;
  }
  return keep_evenly(std::move(candidates), frames_per_episode);
}

// A planner that hands each replan to the expert with probability `mix`.
class MixedDriver : public Planner {
 public:
  MixedDriver(Planner& learner, double mix, std::uint64_t seed)
      : learner_(learner), expert_(make_planner("expert")), mix_(mix), rng_(seed) {}
  std::string name() const override { return learner_.name(); }
  double rate_hz() const override { return learner_.rate_hz(); }
  void reset() override {
    learner_.reset();
    expert_->reset();
  }
  PlannerOutput plan(const World& world) override {
    // The expert plans every time (its hysteresis needs its own history); the draw
    // decides whose plan drives.
    if (mix_ <= 0) return learner_.plan(world);
    PlannerOutput e = expert_->plan(world);
    if (rng_.uniform() < mix_) return e;
    return learner_.plan(world);
  }

 private:
  Planner& learner_;
  std::unique_ptr<Planner> expert_;
  double mix_;
  Rng rng_;
};

std::vector<EpisodeFrame> rollout_episode_driven(const std::string& family, std::uint64_t seed,
                                                 int frames_per_episode, double plan_dt, Planner& driver,
                                                 double expert_mix) {
  MixedDriver mixed(driver, expert_mix, mix64(seed * 7919u + 13u) ^ fnv1a64(family));
  ExpertConfig ecfg;
  ecfg.dt = plan_dt;
  std::vector<EpisodeFrame> candidates;
  ExpertPlan prev;
  bool have_prev = false;
  long next_label = 1;  // label the state at every multiple of plan_dt (t = 0 excluded: no motion yet)
  HarnessConfig hc;
  hc.compare_with_expert = false;
  hc.expert = ecfg;
  run_episode(make_world(family, seed), mixed, hc, [&](const World& world, const PlannerOutput&) {
    if (world.time() + 1e-6 < static_cast<double>(next_label) * plan_dt) return;
    ++next_label;
    const Robot& robot = world.scene().robot;
    if ((world.scene().goal - Vec2(robot.pose.x, robot.pose.y)).norm() < world.info().goal_tolerance) return;
    prev = expert_plan(world, ecfg, have_prev ? &prev : nullptr);
    have_prev = true;
    candidates.push_back(labelled_frame(world, prev));
  });
  return keep_evenly(std::move(candidates), frames_per_episode);
}

DatasetSummary generate_dataset(const DatasetConfig& config, DatasetProgress* progress) {
  config.validate();
  const auto t0 = std::chrono::steady_clock::now();
  namespace fs = std::filesystem;
  fs::create_directories(config.out / "images");
  if (config.write_lidar) fs::create_directories(config.out / "lidar");
  if (fs::exists(config.out / "manifest.jsonl"))
    throw SimError(ErrorKind::kConflict, "dataset: " + (config.out / "manifest.jsonl").string() + " already exists");

  std::vector<std::string> families = config.families;
  if (families.empty()) {
    families = config.split == DatasetSplit::kHeldOut ? families_in_split(FamilySplit::kHeldOut)
               : config.split == DatasetSplit::kAll   ? scenario_families()
                                                      : families_in_split(FamilySplit::kTraining);
  }
  const int nf = static_cast<int>(families.size());
  if (progress) progress->episodes_total = config.episodes;

  std::vector<std::vector<Sample>> per_episode(static_cast<std::size_t>(config.episodes));
  std::atomic<int> next{0};
  std::mutex error_mutex;
  std::string first_error;
  std::optional<ErrorKind> error_kind;

  auto worker = [&] {
    std::unique_ptr<Planner> driver;  // one per worker thread: planners keep per-episode state
    for (;;) {
      const int ep = next.fetch_add(1);
      if (ep >= config.episodes) return;
      try {
        const std::string& family = families[static_cast<std::size_t>(ep % nf)];
        const std::uint64_t seed = config.seed + static_cast<std::uint64_t>(ep / nf) + split_offset(config.split);
        if (!config.driver.empty() && !driver) driver = make_planner(config.driver, config.driver_options);
        const auto frames = driver ? rollout_episode_driven(family, seed, config.frames_per_episode, config.plan_dt,
                                                            *driver, config.expert_mix)
                                   : rollout_episode(family, seed, config.frames_per_episode, config.plan_dt);
        auto& out = per_episode[static_cast<std::size_t>(ep)];
        for (const auto& f : frames) {
          Sample s;
          const std::string stem = padded(ep, 6) + "-" + padded(f.frame, 2);
          s.id = family + "-" + padded(static_cast<long>(seed), 6) + "-" + padded(f.frame, 2);
          s.scenario = family;
          s.seed = seed;
          s.split = config.split == DatasetSplit::kAll ? (is_held_out(family) ? "heldout" : "train")
                                                       : dataset_split_name(config.split);
          s.image = "images/" + stem + ".png";
          write_bytes(config.out / s.image, encode_png(render_camera(f.scene, config.camera)));
          if (config.write_lidar) {
            s.lidar = "lidar/" + stem + ".pcd";
            model::write_pcd(config.out / s.lidar, simulate_lidar(f.scene, config.lidar, lidar_seed(f.scene)));
          }
          s.goal = f.goal;
          s.expert = f.expert;
          s.action = std::string(action_name(f.action));
          const Captions c = make_captions(f.scene, f.action, mix64(seed * 1000003u + static_cast<std::uint64_t>(f.frame)) ^ fnv1a64(family), config.teacher);
          s.caption_long = c.long_text;
          s.caption_short = c.short_text;
          s.episode = ep;
          s.frame = f.frame;
          s.time = f.scene.time;
          out.push_back(std::move(s));
          if (progress) progress->samples_done.fetch_add(1);
        }
      } catch (const Error& e) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!error_kind) {
          error_kind = e.kind();
          first_error = e.what();
        }
        next.store(config.episodes);
        return;
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!error_kind) {
          error_kind = ErrorKind::kInternal;
          first_error = e.what();
        }
        next.store(config.episodes);
        return;
      }
      if (progress) progress->episodes_done.fetch_add(1);
    }
  };
  int threads = config.threads > 0 ? config.threads : static_cast<int>(std::thread::hardware_concurrency());
  threads = std::clamp(threads, 1, std::max(1, config.episodes));
  std::vector<std::thread> pool;
  for (int i = 1; i < threads; ++i) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  if (error_kind) throw SimError(*error_kind, "dataset: " + first_error);

  // The manifest, in episode and frame order: written last and atomically, so a set
  // with a manifest is complete.
  DatasetSummary summary;
  std::string manifest;
  for (const auto& ep : per_episode)
    for (const auto& s : ep) {
      manifest += sample_to_json(s).dump();
      manifest += '\n';
      ++summary.samples;
    }
  write_file_atomic(config.out / "manifest.jsonl", manifest);
  summary.episodes = config.episodes;
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return summary;
}

}  // namespace olivia::sim
