#include "olivia/sim/route.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace olivia::sim {

double wrap_angle(double a) {
  constexpr double kPi = 3.14159265358979323846;
  a = std::fmod(a + kPi, 2 * kPi);
  if (a <= 0) a += 2 * kPi;
  return a - kPi;
}

double route_length(const std::vector<Vec2>& route) {
  double len = 0;
  for (std::size_t i = 1; i < route.size(); ++i) len += (route[i] - route[i - 1]).norm();
  return len;
}

Vec2 route_point(const std::vector<Vec2>& route, double s) {
  if (route.empty()) return Vec2::Zero();
  if (s <= 0) return route.front();
  for (std::size_t i = 1; i < route.size(); ++i) {
    const double seg = (route[i] - route[i - 1]).norm();
    if (s <= seg && seg > 1e-9) return route[i - 1] + (route[i] - route[i - 1]) * (s / seg);
    s -= seg;
  }
  return route.back();
}

Vec2 route_tangent(const std::vector<Vec2>& route, double s) {
  if (route.size() < 2) return Vec2(1, 0);
  for (std::size_t i = 1; i < route.size(); ++i) {
    const double seg = (route[i] - route[i - 1]).norm();
    if ((s <= seg || i + 1 == route.size()) && seg > 1e-9) return (route[i] - route[i - 1]) / seg;
    s -= seg;
  }
  return (route.back() - route[route.size() - 2]).normalized();
}

RouteProjection project_on_route(const std::vector<Vec2>& route, const Vec2& p) {
  RouteProjection out;
  if (route.empty()) return out;
  if (route.size() == 1) {
    out.point = route.front();
    return out;
  }
  double best = std::numeric_limits<double>::infinity();
  double acc = 0;
  for (std::size_t i = 1; i < route.size(); ++i) {
    const Vec2 a = route[i - 1], ab = route[i] - route[i - 1];
    const double seg = ab.norm();
    if (seg < 1e-9) continue;
    const Vec2 t = ab / seg;
    const double u = std::clamp((p - a).dot(t), 0.0, seg);
    const Vec2 q = a + u * t;
    const double dist = (p - q).norm();
    if (dist < best - 1e-12) {
      best = dist;
      out.s = acc + u;
      out.point = q;
      out.tangent = t;
      const Vec2 r = p - q;
      out.d = t.x() * r.y() - t.y() * r.x();  // cross(t, r): left positive
      // Beyond the ends, the offset is measured across the tangent only.
      if ((u <= 0 && i == 1) || (u >= seg && i + 1 == route.size())) {
        out.d = Vec2(-t.y(), t.x()).dot(r);
      }
    }
    acc += seg;
  }
  return out;
}

Vec2 route_offset_point(const std::vector<Vec2>& route, double s, double d) {
  const Vec2 t = route_tangent(route, s);
  return route_point(route, s) + d * Vec2(-t.y(), t.x());
}

std::array<double, 3> goal_in_robot_frame(const Pose2& robot, const Vec2& goal, const std::vector<Vec2>& route) {
  const Vec2 g = world_to_robot(robot, goal);
  double heading = std::atan2(g.y(), g.x()) + robot.phi;
  if (route.size() >= 2) {
    const Vec2 d = route.back() - route[route.size() - 2];
    if (d.norm() > 1e-9) heading = std::atan2(d.y(), d.x());
  }
  return {g.x(), g.y(), wrap_angle(heading - robot.phi)};
}

}  // namespace olivia::sim
