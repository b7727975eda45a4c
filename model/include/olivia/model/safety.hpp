// What the planner's answer becomes before a robot acts on it (beyond the paper):
// goals as robots give them (no trajectory past the goal, rest and align at it, turn
// to a goal behind) and the safety shield (a selected trajectory that would pass
// within the robot's radius of a LiDAR point is replaced by the best-scored safe one,
// or the command is a stop). Free functions over plain data, navigation2 style.
#pragma once

#include <string>
#include <vector>

#include "olivia/model/controller.hpp"
#include "olivia/model/lidar_io.hpp"

namespace olivia::model {

struct GoalConfig {
  double reach_tolerance = 0.15;  // m: the goal is reached within this distance
  double phi_tolerance = 0.15;    // rad: and, when phi is given, within this heading
  double behind_angle = 1.75;     // rad (~100 deg): a goal at a larger bearing is turned to in place
};

struct ShieldConfig {
  double robot_radius = 0.30;  // m, from the robot's centre
  double min_z = 0.05;         // m: LiDAR points below (the floor) or above (overhangs
  double max_z = 2.00;         //    the robot passes under) are not obstacles
};

// The goal in the robot frame; has_phi: the robot asked to arrive with heading phi.
struct Goal {
  double x = 0, y = 0, phi = 0;
  bool has_phi = false;
};

// No pose past the goal: the point of the trajectory (poses joined by segments) nearest
// the goal is found; when it is within reach_tolerance of the goal, that point becomes
// the goal and every later pose is held there (heading of the segment that got there).
// Returns true when the trajectory was cut.
bool clamp_to_goal(std::vector<Pose3>& poses, const Goal& goal, const GoalConfig& config);

// The first pose index (1-based along the trajectory: segment i ends at pose i) whose
// segment passes within robot_radius of an obstacle point, or -1 when none does.
// Points farther than the trajectory's reach are skipped in one pass.
int first_collision(const std::vector<Pose3>& poses, const PointCloud& cloud, const ShieldConfig& config);

struct ShieldReport {
  bool enabled = false;
  int original = -1;     // the TSM's choice
  int selected = -1;     // after the shield (== original when it was safe)
  bool replaced = false; // another trajectory was chosen
  bool stop = false;     // none was safe: the command is a stop
  std::vector<int> unsafe;  // indices of the trajectories that collide
};

// scores: the TSM's score of each trajectory (higher is better).
ShieldReport shield_select(const std::vector<std::vector<Pose3>>& trajectories, const std::vector<float>& scores,
                           int selected, const PointCloud& cloud, const ShieldConfig& config);

enum class GoalMode { kTrack, kTurnToGoal, kAlign, kReached };
const char* goal_mode_name(GoalMode m);

struct GoalReport {
  double distance = 0;  // m
  double bearing = 0;   // rad, atan2(y, x)
  GoalMode mode = GoalMode::kTrack;
  bool reached() const { return mode == GoalMode::kReached; }
};

// The mode for this goal: reached (within tolerance, heading too when given), align
// (at the goal, heading off), turn (the goal is behind, beyond behind_angle), track.
GoalReport goal_report(const Goal& goal, const GoalConfig& config);

// The command for a mode other than kTrack: rotate in place towards the goal's bearing
// (kTurnToGoal) or its phi (kAlign), or come to rest (kReached); always within the
// controller's limits from (v_now, omega_now).
VelocityCommand goal_command(const GoalReport& report, const Goal& goal, double v_now, double omega_now,
                             const ControllerConfig& config);

}  // namespace olivia::model
