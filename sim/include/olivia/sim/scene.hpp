// A snapshot of the synthetic social world: the contract between the world
// (scenarios, social force, expert) and what observes it (camera, LiDAR, teacher).
// World frame: x east, y north, z up, metres; headings counter-clockwise, radians.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "olivia/model/error.hpp"

namespace olivia::sim {

class SimError : public Error {
 public:
  using Error::Error;
};

using Vec2 = Eigen::Vector2d;
struct Color {  // 8-bit RGB
  std::uint8_t r = 128, g = 128, b = 128;
};

// A planar pose: position and heading phi (counter-clockwise from +x).
struct Pose2 {
  double x = 0, y = 0, phi = 0;
};

// A vertical wall segment from a to b (also door frames and corridor sides).
struct Wall {
  Vec2 a{0, 0}, b{0, 0};
  double height = 2.5;
  Color color{200, 200, 190};
};

enum class DoorState { kOpen, kClosed, kHalfOpen };

// A door in a wall: the gap from a to b; a closed door blocks like a wall.
struct Door {
  Vec2 a{0, 0}, b{0, 0};
  DoorState state = DoorState::kOpen;
  Color color{120, 80, 50};
};

// A box-shaped object standing on the floor (bench, plant, cart, pillar, desk, bin).
struct Object {
  std::string kind;  // "bench", "plant", "cart", "pillar", "desk", "bin", ...
  Vec2 center{0, 0};
  Vec2 half_extent{0.3, 0.3};  // along the object's own axes
  double yaw = 0;
  double height = 1.0;
  Color color{90, 140, 90};
};

// Something only the camera can read: a wall sign or a floor marking.
struct Marking {
  std::string kind;  // "keep_right", "wet_floor", "slow_zone", "queue_here", "arrow"
  Vec2 position{0, 0};
  double yaw = 0;           // direction the marking faces or points
  bool on_floor = true;     // false: a sign on a stand or wall at sign_height
  double sign_height = 1.2;
  Color color{240, 200, 0};
  double size = 0.6;        // m: a floor marking's half-extent (wet_floor: the area to keep off)
};

enum class MobilityAid { kNone, kCane, kWalker, kWheelchair };

struct Person {
  int id = 0;
  Vec2 pos{0, 0};
  Vec2 vel{0, 0};
  double heading = 0;      // the way the body faces (for a standing person too)
  double radius = 0.25;    // body radius used for distances (edge to edge)
  double height = 1.75;
  Color shirt{50, 80, 160};
  Color trousers{40, 40, 40};
  int group = -1;          // index into Scene::groups, -1 when alone
  bool walking = true;
  bool child = false;
  MobilityAid aid = MobilityAid::kNone;
  bool vulnerable() const { return child || aid != MobilityAid::kNone; }
};

struct Group {
  int id = 0;
  bool moving = false;     // false: a static conversational group
  Vec2 center{0, 0};
  double radius = 0.8;     // the space the group occupies, robots pass around it
};

struct Robot {
  Pose2 pose;
  double v = 0, omega = 0;
  double radius = 0.3;     // Jackal-like footprint, as a circle
};

// Everything visible and measurable at one instant.
struct Scene {
  std::string scenario;    // family name, e.g. "narrow_hallway"
  std::uint64_t seed = 0;
  double time = 0;         // seconds since the episode began
  std::vector<Wall> walls;
  std::vector<Door> doors;
  std::vector<Object> objects;
  std::vector<Marking> markings;
  std::vector<Person> people;
  std::vector<Group> groups;
  Robot robot;
  Vec2 goal{0, 0};         // world frame
  Color floor{170, 165, 155};
  double light = 1.0;      // brightness factor, 0.6 .. 1.3
};

// The expert's high-level navigation actions (a fixed vocabulary; also the TSM's labels).
enum class Action {
  kContinueStraight,
  kVeerLeft,
  kVeerRight,
  kSlowDown,
  kStopAndYield,
  kTurnLeft,
  kTurnRight,
  kFollow,
};
inline constexpr std::array<std::string_view, 8> kActionNames = {
    "continue_straight", "veer_left", "veer_right", "slow_down",
    "stop_and_yield",    "turn_left", "turn_right", "follow"};
inline std::string_view action_name(Action a) { return kActionNames[static_cast<int>(a)]; }
Action action_from_name(std::string_view name);  // throws SimError(kInvalidArgument)

// A trajectory: 11 poses (the current pose (0,0,0) and 10 future ones) in the
// robot frame of the current pose (x forward, y left), dt seconds apart.
using Trajectory = std::array<Pose2, 11>;

// Transforms between the world frame and a robot frame.
Vec2 world_to_robot(const Pose2& robot, const Vec2& p);
Vec2 robot_to_world(const Pose2& robot, const Vec2& p);

}  // namespace olivia::sim
