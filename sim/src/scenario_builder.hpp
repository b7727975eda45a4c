// Private helpers for building scenario families (scenarios.cpp, scenario_families.cpp).
// Families are written in a local frame (robot at the origin facing +x); finish()
// places the whole scene at a seeded pose in the world frame.
#pragma once

#include <cmath>
#include <string>
#include <vector>

#include "olivia/sim/rng.hpp"
#include "olivia/sim/scenarios.hpp"
#include "olivia/sim/world.hpp"

namespace olivia::sim::detail {

constexpr double kPi = 3.14159265358979323846;

enum class Kind { kAdult, kChild, kCane, kWalker, kWheelchair };

class Builder {
 public:
  Builder(std::string_view family, std::uint64_t seed);

  Rng& rng() { return rng_; }
  Scene& scene() { return scene_; }
  ScenarioInfo& info() { return info_; }

  // Walls of a straight corridor along x from x0 to x1, |y| = half_width.
  void corridor(double x0, double x1, double half_width);
  void wall(Vec2 a, Vec2 b);
  void object(const std::string& kind, Vec2 c, Vec2 half, double yaw, double height);
  void marking(const std::string& kind, Vec2 pos, double yaw, bool on_floor, double size = 0.6);
  // Random kind: vulnerable with probability p_vulnerable.
  Kind random_kind(double p_vulnerable);
  // Adds a walker going through `waypoints` (starting at `start`). Returns its index.
  int walker(Vec2 start, std::vector<Vec2> waypoints, double speed, Kind kind = Kind::kAdult,
             int group = -1);
  // Sets how long a person waits on reaching one of its waypoints.
  void set_wait(int person, std::size_t waypoint, double seconds) {
    intents_.at(person).wait.at(waypoint) = seconds;
  }
  // A standing person (part of a static group, or alone).
  int stander(Vec2 pos, double heading, Kind kind = Kind::kAdult, int group = -1);
  // A static conversational group of n people on a circle of radius r around c,
  // facing the centre. Returns the group index.
  int static_group(Vec2 c, int n, double r);
  // A moving group of n people abreast, walking from start along `dir` through waypoints.
  int moving_group(Vec2 start, const std::vector<Vec2>& waypoints, int n, double speed);
  // Desired speed for an adult (0.8..1.5) or a vulnerable person.
  double speed_for(Kind kind);
  // Maybe put a keep_right sign (probability p) on the right wall at x; returns true if placed.
  bool maybe_keep_right(double p, double x, double half_width);
  // Maybe put a wet_floor area (probability p) at x in [x0, x1], on a random side.
  bool maybe_wet_floor(double p, double x0, double x1, double half_width);
  // Some furniture along the walls (benches, plants, bins) outside [keep_x0, keep_x1] lanes.
  void furnish(double x0, double x1, double half_width, int max_count);

  // A queue of n people standing from `head` back along -dir, facing dir.
  QueueSpec& queue(Vec2 head, Vec2 dir, int n, double spacing, Vec2 exit);

  World finish(std::vector<Vec2> route, double time_limit = 0);

 private:
  Color shirt();
  Color trousers();
  Rng rng_;
  Scene scene_;
  std::vector<PersonIntent> intents_;
  ScenarioInfo info_;
  std::vector<QueueSpec> queues_;
};

// Family builders (scenario_families.cpp).
World build_narrow_hallway(Builder& b);
World build_blind_corner(Builder& b);
World build_static_groups(Builder& b);
World build_dynamic_groups(Builder& b);
World build_doorway(Builder& b);
World build_crossing_flow(Builder& b);
World build_against_traffic(Builder& b);
World build_overtaking(Builder& b);
World build_queue(Builder& b);
World build_yield_to_vulnerable(Builder& b);
World build_wet_floor_hallway(Builder& b);

}  // namespace olivia::sim::detail
