#include "olivia/sim/scene.hpp"

#include <cmath>

namespace olivia::sim {

Action action_from_name(std::string_view name) {
  for (std::size_t i = 0; i < kActionNames.size(); ++i) {
    if (kActionNames[i] == name) return static_cast<Action>(i);
  }
  throw SimError(ErrorKind::kInvalidArgument, "unknown action '" + std::string(name) + "'");
}

Vec2 world_to_robot(const Pose2& robot, const Vec2& p) {
  const double c = std::cos(robot.phi), s = std::sin(robot.phi);
  const double dx = p.x() - robot.x, dy = p.y() - robot.y;
  return {c * dx + s * dy, -s * dx + c * dy};
}

Vec2 robot_to_world(const Pose2& robot, const Vec2& p) {
  const double c = std::cos(robot.phi), s = std::sin(robot.phi);
  return {robot.x + c * p.x() - s * p.y(), robot.y + s * p.x() + c * p.y()};
}

}  // namespace olivia::sim
