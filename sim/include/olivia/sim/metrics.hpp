// The metrics of ARCHITECTURE.md "Metrics", computed the same way everywhere
// (eval CLI, model validation, benchmarks).
#pragma once

#include <string>
#include <vector>

#include "olivia/sim/scene.hpp"
#include "olivia/sim/world.hpp"

namespace olivia::sim {

// Mean over the 10 future poses (indices 1..10) of the squared xy distance, m^2.
double trajectory_mse(const Trajectory& predicted, const Trajectory& reference);
// Symmetric Hausdorff distance between the xy sets of all 11 poses, m.
double trajectory_hausdorff(const Trajectory& a, const Trajectory& b);
// Hausdorff between two point sets (empty sets give 0).
double hausdorff(const std::vector<Vec2>& a, const std::vector<Vec2>& b);
// Length of a polyline.
double path_length(const std::vector<Vec2>& points);
// RMS jerk (m/s^3) of a path sampled every dt: third differences of position.
double rms_jerk(const std::vector<Vec2>& points, double dt);

// Displacement errors (m) of a path against a reference, the trajectory-prediction
// measures: ADE, the mean distance between positions at the same instants, and FDE,
// the distance at the last one.
struct DisplacementError {
  double ade = 0, fde = 0;
};
// Point k of `path` against point k of `reference` (same length; empty gives 0).
DisplacementError displacement_error(const std::vector<Vec2>& path,
                                     const std::vector<Vec2>& reference);
// `path` against a recorded reference (ScenarioInfo::reference) at the reference's
// sample times after its first (the start is shared by construction), `path` held
// at its last position once it ends (an episode that finished early).
DisplacementError reference_error(const TimedPath& path, const TimedPath& reference);
// A point that leaves `from` at times.front() towards `to` at `speed` (m/s) and stops
// there: its position at each of `times` (s).
std::vector<Vec2> straight_line_positions(const Vec2& from, const Vec2& to, double speed,
                                          const std::vector<double>& times);
// The reference row "straight line at `speed`": such a point from the reference's
// first position to its last, scored like reference_error.
DisplacementError straight_line_error(const TimedPath& reference, double speed = 1.2);

// Personal space violation: seconds with the robot's edge within threshold of a
// person's edge. Call add() once per closed-loop step.
struct PsvAccumulator {
  double threshold = 0.25;  // m
  double seconds = 0;
  // min_gap: the smallest robot-person edge-to-edge distance this step.
  void add(double min_gap, double dt) {
    if (min_gap < threshold) seconds += dt;
  }
};

// One closed-loop episode's numbers.
struct EpisodeMetrics {
  std::string scenario;
  unsigned long long seed = 0;
  std::string planner;
  bool success = false;
  bool collision = false;
  std::string collided_with;    // "person" or "obstacle" (a wall, a door, an object) when collision
  double collision_time = 0;    // s into the episode of the (first) collision
  double collision_x = 0, collision_y = 0;  // m, the robot's world position then
  double collision_s = 0, collision_d = 0;  // m along the route and off it (left positive) then
  bool timeout = false;
  double time_to_goal = 0;      // s (the episode's duration when not reached)
  double path_length_ratio = 0; // travelled / straight start-to-goal distance along the route
  double jerk = 0;              // m/s^3 RMS
  double psv_025 = 0;           // s within 0.25 m
  double psv_050 = 0;           // s within 0.5 m
  double min_gap = 0;           // m, smallest robot-person edge gap seen (99 with no people)
  double min_obstacle_gap = 0;  // m, smallest robot-obstacle edge gap seen (99 with no obstacles)
  double mse = 0;               // m^2, mean per-replan open-loop MSE vs the expert
  double hausdorff = 0;         // m, mean per-replan open-loop Hausdorff vs the expert
  int plans = 0;                // number of replans compared
  // Replay families only (ScenarioInfo::reference): the robot's path against the
  // real walker's (reference_error).
  bool has_reference = false;
  double ade = 0;               // m
  double fde = 0;               // m
};

// Mean and (population) standard deviation of one metric over episodes.
struct MeanStd {
  double mean = 0, stddev = 0;
};
MeanStd mean_std(const std::vector<double>& values);

}  // namespace olivia::sim
