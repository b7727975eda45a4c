// Data sets D_SC, D_TPN and D_TSM (paper section V) as a directory, the format
// real recordings (MuSoHu, SCAND, a user's robot) are converted to:
//
//   DIR/manifest.jsonl   one sample a line (keys below)
//   DIR/images/*.png     the first-person RGB frame
//   DIR/lidar/*.pcd      the LiDAR sweep, binary PCD, robot frame
//
// A manifest line (ARCHITECTURE.md "The synthetic social world"):
//   {"id": "narrow_hallway-000007-03", "scenario": "narrow_hallway", "seed": 7, "split": "train",
//    "image": "images/000014-03.png", "lidar": "lidar/000014-03.pcd",
//    "goal": [x, y, phi], "expert": [[x, y, phi] x 11], "action": "veer_right",
//    "caption_long": "...", "caption_short": "...",
//    "episode": 14, "frame": 3, "time": 6.4, "k_star": 2 (D_TSM only)}
// goal and expert are in the robot frame of the frame's pose (x forward, y left,
// phi counter-clockwise), expert poses dt = 0.4 s apart starting at (0, 0, 0).
//
// Generation rolls out episodes with the expert driving the robot (the robot
// tracks the expert's plan exactly, replanning every dt) and keeps K frames per
// episode, evenly spread over it. With a driver (DAgger, Ross et al. 2011) another
// planner drives instead, through the closed-loop harness (follower, limits, people
// reacting), optionally mixed with the expert per replan; every kept frame is still
// labelled with the expert's plan from the state the driver reached, so the data
// covers the states the driver visits and what the expert would do there. Episode i of a run is family i mod F with seed
// (seed + i / F + split offset: train 0, val 1,000,000, test 2,000,000), so the
// splits never share a world. Episodes run on worker threads; every file name and
// the manifest order depend only on the episode and frame index, so the output
// is the same for any thread count.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "olivia/sim/camera.hpp"
#include "olivia/sim/harness.hpp"
#include "olivia/sim/lidar.hpp"
#include "olivia/sim/scene.hpp"
#include "olivia/sim/teacher.hpp"

namespace olivia::sim {

struct Sample {
  std::string id;
  std::string scenario;
  std::uint64_t seed = 0;
  std::string split;
  std::string image;              // relative to the data set directory
  std::string lidar;              // relative; may be empty (D_SC has no LiDAR)
  std::array<double, 3> goal{};   // robot frame
  Trajectory expert{};
  std::string action;             // an action name (scene.hpp kActionNames)
  std::string caption_long, caption_short;
  int episode = -1, frame = -1;   // extras; -1 when absent
  double time = 0;
  std::optional<int> k_star;      // D_TSM only
};

nlohmann::json sample_to_json(const Sample& s);
// Throws SimError(kCorrupt) naming the key when a required key is missing or malformed.
Sample sample_from_json(const nlohmann::json& j);

// Reads DIR/manifest.jsonl. Errors name the line. `check_files` also checks
// that every image (and LiDAR file, when named) exists.
std::vector<Sample> read_manifest(const std::filesystem::path& dir, bool check_files = true);

enum class DatasetSplit { kTrain, kVal, kTest, kHeldOut, kAll };
DatasetSplit parse_dataset_split(const std::string& name);  // train|val|test|heldout|novel|all
const char* dataset_split_name(DatasetSplit s);

struct DatasetConfig {
  std::filesystem::path out;
  std::vector<std::string> families;  // empty: every family of the split
  DatasetSplit split = DatasetSplit::kTrain;
  int episodes = 10;
  std::uint64_t seed = 0;
  int frames_per_episode = 8;
  CameraConfig camera;
  LidarConfig lidar;
  TeacherConfig teacher;
  bool write_lidar = true;             // false: images and captions only (D_SC)
  int threads = 0;                     // 0: std::thread::hardware_concurrency()
  double plan_dt = 0.4;                // s between expert plans (the trajectories' dt)
  // DAgger: the planner that drives (a make_planner name; empty: the expert, exactly),
  // its options, and the probability that the expert drives a given replan instead.
  std::string driver;
  PlannerOptions driver_options;
  double expert_mix = 0.0;
  void validate() const;               // throws SimError(kInvalidArgument)
};

struct DatasetProgress {
  std::atomic<int> episodes_done{0};
  std::atomic<int> samples_done{0};
  int episodes_total = 0;
};

struct DatasetSummary {
  int episodes = 0;
  int samples = 0;
  double seconds = 0;
};

// Writes the data set; the directory is created and must not hold a manifest yet.
DatasetSummary generate_dataset(const DatasetConfig& config, DatasetProgress* progress = nullptr);

// The frames of one episode, as generate_dataset makes them (scene snapshots,
// expert plans), without writing anything: for tests and previews.
struct EpisodeFrame {
  Scene scene;
  Trajectory expert{};
  Action action = Action::kContinueStraight;
  std::array<double, 3> goal{};
  int frame = 0;
};
std::vector<EpisodeFrame> rollout_episode(const std::string& family, std::uint64_t seed,
                                          int frames_per_episode, double plan_dt = 0.4);
// The same with `driver` driving through the harness (reset first), the expert
// taking over a replan with probability expert_mix (seeded by family and seed), every
// frame labelled by the expert at the state reached. Stops at the goal, at a
// collision or at the time limit.
std::vector<EpisodeFrame> rollout_episode_driven(const std::string& family, std::uint64_t seed,
                                                 int frames_per_episode, double plan_dt, Planner& driver,
                                                 double expert_mix);

}  // namespace olivia::sim
