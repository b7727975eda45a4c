// Baseline planners for the closed-loop comparison (paper Table I), all behind
// the Planner interface of harness.hpp:
//   expert       the oracle expert itself (expert.hpp), 5 Hz
//   straight     straight along the route to the goal, ignoring people, 5 Hz
//   dwa_social   DWA with goal, obstacle and social costs; its social term comes
//                from the oracle action and people seen at the last refresh, and
//                is refreshed at 0.6 Hz (like VLM-Social-Nav waiting on GPT-4o)
//   cv_dwa       constant-velocity prediction of people + DWA, 5 Hz (MultiSoc-like)
//   social_force the robot as a social-force agent pulled along the route, 5 Hz
#pragma once

#include "olivia/sim/harness.hpp"

namespace olivia::sim {

// Registers the planners above into the registry (idempotent; make_planner calls it).
void register_builtin_planners();

struct DwaConfig {
  double v_max = 1.0, omega_max = 1.5;
  int v_samples = 6, omega_samples = 13;
  double horizon = 4.0;  // s
  double dt = 0.4;       // s between trajectory poses
  double w_goal = 1.0, w_obstacle = 1.5, w_social = 1.0, w_speed = 0.3;
  double social_gap = 0.6;  // m edge-to-edge below which the social cost rises
};

// The DWA core shared by dwa_social and cv_dwa: samples (v, omega) arcs, scores
// them against walls and `people` predicted at each pose time by `predict`
// (index 0..10), and returns the best as an 11-pose trajectory.
// extra_cost(poses) lets a caller add its own term (the oracle action's preference).
using PeoplePredictor = std::function<std::vector<Vec2>(int step)>;
PlannerOutput dwa_plan(const World& world, const DwaConfig& cfg, const PeoplePredictor& predict,
                       const std::function<double(const Trajectory&)>& extra_cost = {});

}  // namespace olivia::sim
