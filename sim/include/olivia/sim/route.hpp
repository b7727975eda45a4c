// A scenario's route (a polyline from the robot's start to its goal) as free
// functions: arc length, projection, and a Frenet-like (s, d) frame with the
// lateral offset d positive to the left.
#pragma once

#include <array>
#include <vector>

#include "olivia/sim/scene.hpp"

namespace olivia::sim {

struct RouteProjection {
  double s = 0;          // arc length of the closest point
  double d = 0;          // signed lateral offset, left positive
  Vec2 point{0, 0};      // the closest point on the route
  Vec2 tangent{1, 0};    // unit direction of the route there
};

double route_length(const std::vector<Vec2>& route);
// The point at arc length s (clamped to [0, length]).
Vec2 route_point(const std::vector<Vec2>& route, double s);
// Unit tangent of the segment holding arc length s.
Vec2 route_tangent(const std::vector<Vec2>& route, double s);
// Closest point of the route to p. A route of one point projects everything onto it.
RouteProjection project_on_route(const std::vector<Vec2>& route, const Vec2& p);
// route_point(s) + d * left normal at s.
Vec2 route_offset_point(const std::vector<Vec2>& route, double s, double d);

// The goal as a planner is given it: (x, y) in the robot frame of `robot`, and the
// heading the robot should arrive with, relative to its own: the direction of the
// route's last segment (the bearing to the goal when the route has no length).
// The data sets' "goal" and every planner adapter use this one definition, so that
// the model sees in closed loop what it was trained on.
std::array<double, 3> goal_in_robot_frame(const Pose2& robot, const Vec2& goal, const std::vector<Vec2>& route);

// Wraps an angle to (-pi, pi].
double wrap_angle(double a);

}  // namespace olivia::sim
