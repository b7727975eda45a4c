// The synthetic social world: a Scene stepped at a fixed dt, people moved by the
// social force model (social_force.hpp), plus what a scenario knows that the
// snapshot does not show (people's intentions, the robot's route, blind corners).
//
// The world moves people only; the robot is placed by whoever drives it
// (harness.hpp follows a planner; set_robot places it directly). People treat the
// robot as one more agent and avoid it. A World is a value: copy it to roll the
// future forward (the expert does).
//
// A person may instead be replayed (PersonIntent::script, the `replay` families,
// replay.hpp): their position follows a recorded track whatever the forces, the
// robot included, and before the track's first sample and after its last they are
// absent: parked at PersonIntent::absent_at, far beyond every sensor, and left out
// of the harness's collision and PSV checks (World::present).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "olivia/sim/scene.hpp"
#include "olivia/sim/social_force.hpp"

namespace olivia::sim {

// A recorded path: positions (world frame) at strictly increasing times (s since
// the episode began).
struct TimedPath {
  std::vector<double> time;
  std::vector<Vec2> pos;  // one per time
  bool empty() const { return time.empty(); }
};
// The position at time t, linear between samples, held at the ends outside them.
Vec2 path_position(const TimedPath& path, double t);
// The velocity at time t: that of the segment holding t (the last one at and after
// the last sample, the first before the first); zero for fewer than two samples.
Vec2 path_velocity(const TimedPath& path, double t);
// True when t lies within [first, last sample] (1e-6 s of slack for summed steps).
bool path_covers(const TimedPath& path, double t);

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
  // Replayed: non-empty overrides everything above; the person is at
  // path_position(script, time) while path_covers it, else absent at `absent_at`.
  TimedPath script;
  Vec2 absent_at{0, 0};
  bool scripted() const { return !script.empty(); }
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
  // Replay families: the real path of the walker the robot replaces (its samples,
  // 0.4 s apart, from t = 0), the reference for ADE/FDE (harness.hpp). Empty otherwise.
  TimedPath reference;
  std::string reference_name;          // "<recording> person <id>", for reports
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
  // False for a replayed person outside their recording (absent, parked far away).
  bool present(std::size_t person) const;
  // Advance people by one dt (the robot stays where it is).
  void step();
  // Advance n steps.
  void step(int n);

 private:
  void update_groups();
  void update_queues();
  // Puts every replayed person where their script says at time t.
  void place_scripted(double t);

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
// Edge-to-edge distance (m) from the robot's disc to the nearest wall, closed door or
// object; infinity with none.
double robot_obstacle_gap(const Robot& robot, const std::vector<Segment>& obstacles);
// True when the robot's disc overlaps one: its gap below -1 mm.
bool robot_hits_obstacle(double obstacle_gap);
bool robot_hits_obstacle(const Robot& robot, const std::vector<Segment>& obstacles);

}  // namespace olivia::sim
