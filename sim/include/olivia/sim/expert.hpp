// The expert: a planner that knows the people's future motion (it rolls a copy
// of the world forward) and follows North American social norms: keep right,
// pass groups around and not through them, keep a personal distance, give right
// of way to vulnerable people, slow down at blind corners, yield in doorways,
// follow when passing is unsafe, and obey visual cues (keep_right sign, wet_floor
// area, closed door).
//
// Planning: a lattice of candidates over the 4 s horizon, each a target lateral
// offset from the scenario's route (reached by a smooth blend) times a speed
// profile; every candidate is rolled out as 11 poses at dt 0.4 s and scored
// against the predicted people with social costs (the critics of expert_cost.hpp,
// weights in ExpertCostWeights); the cheapest wins. The action
// label follows a fixed rule from the chosen candidate (label_action below).
#pragma once

#include "olivia/sim/scene.hpp"
#include "olivia/sim/world.hpp"

namespace olivia::sim {

// The weights of the expert's cost terms (expert_cost.hpp, one critic each), per second
// of the horizon unless said; distances in m, speeds in m/s. Each weight lives here only.
struct ExpertCostWeights {
  double discount = 0.98;            // per fine step: later steps count less
  // obstacles: walls, closed doors, objects
  double obstacle_hit = 3000;        // closer than ExpertConfig::wall_clearance (x (1 + depth))
  double obstacle_near = 2.0;        // graded inside obstacle_near_distance
  double obstacle_near_distance = 0.4;
  // people, as predicted
  double person_reach = 5.0;         // m: people further than this are ignored
  double person_contact = 20000;     // gap below person_contact_gap
  double person_contact_gap = 0.05;
  double personal_space = 12;        // adults, squared shortfall of comfort_gap
  double personal_space_vulnerable = 30;  // children, mobility aids (vulnerable_gap)
  double facing = 0.6;               // extra share in front of where a person faces
  double too_close = 150;            // linear below min_gap (+ vulnerable_extra_gap)
  double vulnerable_extra_gap = 0.3;
  double pass_on_left = 8;           // passing someone on our line on their right side
  double pass_on_left_range = 2.0;
  // groups, queues, markings, corners, doors
  double group_inside = 300;
  double group_margin = 40;          // squared shortfall of ExpertConfig::group_margin
  double queue_cut = 200;
  double queue_gap = 0.35;
  double wet_floor = 150;
  double slow_zone = 40;             // squared excess over slow_zone_speed
  double slow_zone_speed = 0.5;
  double blind_corner = 60;          // squared excess over ExpertConfig::blind_corner_speed
  double doorway = 40;               // in a doorway someone is coming through
  // lane and progress
  double keep_right = 1.0;           // squared offset from the preferred lane
  double keep_right_sign = 4.0;      // the same with a keep_right sign in view
  double keep_right_to_the_right = 0.3;  // share of the cost for an offset to the right
  double progress = 10;              // per m gained towards the goal over the rollout (a reward)
  // between plans (closed loop)
  double hysteresis_offset = 0.8;    // per m of target offset changed
  double hysteresis_speed = 0.5;     // per m/s of cruise speed changed
};

struct ExpertConfig {
  double dt = 0.4;                  // s between trajectory poses
  double v_max = 1.0;               // m/s (Jackal-like)
  double a_max = 1.0;               // m/s^2
  double comfort_gap = 1.0;         // m edge to edge preferred from an adult
  double vulnerable_gap = 1.7;      // m preferred from a child or a person with a mobility aid
  double min_gap = 0.5;             // m edge to edge below which a candidate is heavily penalised
  double group_margin = 0.5;        // m kept outside a static group's circle
  double wall_clearance = 0.08;     // m edge to wall below which a candidate is rejected
  double blind_corner_speed = 0.45; // m/s near a blind corner
  double blind_corner_radius = 2.5; // m
  double keep_right_offset = 0.15;  // m right of the lane centre to keep to (a sign: the right lane)
  // Visual cues: when false the expert is "blind" to what only a camera shows
  // (mobility aids and children, keep_right signs, wet_floor markings, the way
  // people face); used to measure how much the image matters.
  bool use_visual_cues = true;
  ExpertCostWeights weights;
};

struct ExpertPlan {
  Trajectory trajectory{};   // robot frame of the current pose, pose 0 = (0, 0, 0)
  Action action = Action::kContinueStraight;
  double v = 0, omega = 0;   // the first command of the chosen candidate
  double cost = 0;
  double target_offset = 0;  // m, chosen lateral offset from the route (left positive)
  double speed = 0;          // m/s, chosen cruise speed
};

// Plans from the current state of `world` (its robot, people and intentions).
// `previous` (optional) is the last plan, for hysteresis in closed loop.
ExpertPlan expert_plan(const World& world, const ExpertConfig& config = {},
                       const ExpertPlan* previous = nullptr);

// The deterministic action rule: from the chosen trajectory (robot frame), the
// route's own turn over the horizon (radians, left positive), the offset change
// (m, left positive), whether someone ahead walks the same way within reach, and
// v_ref, the speed the route allows (v_max, less when the goal is within the horizon):
//   mean speed < 0.15 m/s (v_ref >= 0.3)       -> stop_and_yield
//   route turn > 0.6 rad and the path turns    -> turn_left / turn_right
//   |offset change| >= 0.3 m                   -> veer_left / veer_right
//   slower than 0.75 v_ref with a leader ahead -> follow
//   slower than 0.75 v_ref                     -> slow_down
//   otherwise (arriving at the goal included)  -> continue_straight
Action label_action(const Trajectory& trajectory, double dt, double route_turn,
                    double offset_change, bool leader_ahead, double v_ref);

// A trajectory that simply follows the route at a lateral offset (left positive)
// and cruise speed, ignoring people (the "straight" baseline, and a reference).
Trajectory route_trajectory(const World& world, double offset, double speed,
                            const ExpertConfig& config = {});

// Rolls people forward with the robot following `robot_traj` (robot frame of the
// current pose, dt apart); returns the people at each of the 11 poses' times.
std::vector<std::vector<Person>> predict_people(const World& world, const Trajectory& robot_traj,
                                                double dt);

}  // namespace olivia::sim
