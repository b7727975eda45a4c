// The synthetic social world: a Scene stepped at a fixed dt, people moved by the
// social force model (social_force.hpp), plus what a scenario knows that the
// snapshot does not show (people's intentions, the robot's route, blind corners).
//
// The world moves people only; the robot is placed by whoever drives it
// (harness.hpp follows a planner; set_robot places it directly). People treat the
// robot as one more agent and avoid it. A World is a value: copy it to roll the
// future forward (the expert does).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "olivia/sim/scene.hpp"
#include "olivia/sim/social_force.hpp"

namespace olivia::sim {

// Where a person is going: waypoints in order, waiting `wait[i]` seconds at waypoint i.
struct PersonIntent {
  std::vector<Vec2> waypoints;
  std::vector<double> wait;     // same length as waypoints (0 = walk on)
  std::size_t next = 0;         // index of the waypoint being walked to
  double wait_left = 0;         // seconds still to wait at the current waypoint
  double desired_speed = 1.2;   // m/s, 0.6 .. 1.6 (slower for vulnerable people)
  double relaxation = 0.5;      // s, tau of the goal-driving force
  bool loop = false;            // restart the waypoint list when done
  bool stationary = false;      // a member of a static group: never moves
};

// A queue: members stand in slots from `head` back along -`dir`; every
// `service_time` seconds the front person leaves for `exit` and the rest move up.
struct QueueSpec {
  Vec2 head{0, 0};
  Vec2 dir{1, 0};               // the way the queue faces (unit)
  double spacing = 0.9;
  double service_time = 6.0;
  double timer = 0;
  Vec2 exit{0, 0};
  std::vector<int> members;     // person indices, front first
};

// What the scenario knows beyond the snapshot.
struct ScenarioInfo {
  std::string family;
  bool held_out = false;               // a family kept out of training
  std::vector<Vec2> route;             // the robot's reference path, start .. goal (world)
  std::vector<Vec2> blind_corners;     // places where people may appear unseen: slow down
  double corridor_half_width = 0;      // > 0 for corridor-like families (keep right)
  double time_limit = 40;              // s, an episode times out after this
  double goal_tolerance = 0.4;         // m
};

struct WorldConfig {
  double dt = 0.1;  // s
  SocialForceParams force;
};

class World {
 public:
  World() = default;
  World(Scene scene, std::vector<PersonIntent> intents, ScenarioInfo info,
        WorldConfig config = {});

  const Scene& scene() const { return scene_; }
  Scene& mutable_scene() { return scene_; }
  const std::vector<PersonIntent>& intents() const { return intents_; }
  std::vector<PersonIntent>& mutable_intents() { return intents_; }
  const ScenarioInfo& info() const { return info_; }
  const WorldConfig& config() const { return config_; }
  std::vector<QueueSpec>& queues() { return queues_; }
  const std::vector<QueueSpec>& queues() const { return queues_; }
  double dt() const { return config_.dt; }
  double time() const { return scene_.time; }
  // Cached obstacle segments (walls, closed doors, objects); refresh after editing them.
  const std::vector<Segment>& obstacles() const { return obstacles_; }
  void refresh_obstacles();

  void set_robot(const Robot& robot) { scene_.robot = robot; }
  // Advance people by one dt (the robot stays where it is).
  void step();
  // Advance n steps.
  void step(int n);

 private:
  void update_groups();
  void update_queues();

  Scene scene_;
  std::vector<PersonIntent> intents_;
  ScenarioInfo info_;
  WorldConfig config_;
  std::vector<QueueSpec> queues_;
  std::vector<Segment> obstacles_;
};

// Edge-to-edge distance between the robot and a person (negative when overlapping).
double robot_person_gap(const Robot& robot, const Person& person);
// True when segments [a, b] and [c, d] cross.
bool segments_intersect(const Vec2& a, const Vec2& b, const Vec2& c, const Vec2& d);
// True when no obstacle segment blocks the straight line from `from` to `to`.
bool line_of_sight(const Vec2& from, const Vec2& to, const std::vector<Segment>& obstacles);
// True when the robot's disc overlaps a wall, closed door or object.
bool robot_hits_obstacle(const Robot& robot, const std::vector<Segment>& obstacles);

}  // namespace olivia::sim
