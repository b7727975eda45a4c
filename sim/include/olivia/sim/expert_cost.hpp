// The expert's cost (expert.hpp) as a list of named, weighted terms ("critics").
// A candidate rollout is scored one fine step at a time: every critic looks at the
// robot's position, heading and speed at that step, the people predicted for that
// time and the scene, and returns its cost for the step (per second, weights from
// ExpertCostWeights); the step's sum is scaled by dt and the discount. Progress
// towards the goal is a reward over the whole rollout, hysteresis a cost between
// plans. Each critic is a free function, tested on its own (tests/sim/expert_cost_test.cpp).
#pragma once

#include <string_view>
#include <vector>

#include "olivia/sim/expert.hpp"
#include "olivia/sim/world.hpp"

namespace olivia::sim {

// What the critics know of the plan being made.
struct CostContext {
  const World* world = nullptr;
  const ExpertConfig* cfg = nullptr;
  double d_pref = 0;        // m, preferred lateral offset from the route (left positive)
  bool keep_right_sign = false;
  double length = 0;        // m, of the route
};

// One fine step of a candidate rollout.
struct CostStep {
  Vec2 p = Vec2::Zero();     // world position
  Vec2 head = Vec2::UnitX(); // unit heading
  double v = 0;              // m/s
  double d = 0;              // m, lateral offset from the route
  double s = 0;              // m, arc length along the route
  const std::vector<Person>* people = nullptr;  // predicted for this step's time
};

using CriticFn = double (*)(const CostStep&, const CostContext&);
struct Critic {
  std::string_view name;
  CriticFn fn;
};

// In the order they are summed.
const std::vector<Critic>& expert_critics();

double critic_obstacles(const CostStep& step, const CostContext& ctx);   // walls, closed doors, objects
double critic_people(const CostStep& step, const CostContext& ctx);      // contact, personal space, passing side
double critic_groups(const CostStep& step, const CostContext& ctx);      // not through a group
double critic_queues(const CostStep& step, const CostContext& ctx);      // not through a queue (camera cue)
double critic_markings(const CostStep& step, const CostContext& ctx);    // wet floor, slow zone (camera cue)
double critic_blind_corners(const CostStep& step, const CostContext& ctx);
double critic_doorways(const CostStep& step, const CostContext& ctx);    // right of way to people coming through
double critic_keep_right(const CostStep& step, const CostContext& ctx);  // the preferred lane

// The reward for progress over a rollout: weights.progress x metres gained towards the
// goal along the route (straight at it over the last 1.5 m), from (s0, p0) to (s1, p1).
double progress_reward(double s0, const Vec2& p0, double s1, const Vec2& p1, const CostContext& ctx);

// The cost of changing the plan's target offset and speed since the previous plan.
double hysteresis_cost(double target, double speed, const ExpertPlan* previous, const ExpertCostWeights& w);

}  // namespace olivia::sim
