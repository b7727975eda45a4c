#include "olivia/sim/social_force.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace olivia::sim {

Vec2 closest_on_segment(const Vec2& p, const Vec2& a, const Vec2& b) {
  const Vec2 ab = b - a;
  const double len2 = ab.squaredNorm();
  if (len2 < 1e-12) return a;
  const double t = std::clamp((p - a).dot(ab) / len2, 0.0, 1.0);
  return a + t * ab;
}

double segment_distance(const Vec2& p, const Vec2& a, const Vec2& b) {
  return (p - closest_on_segment(p, a, b)).norm();
}

namespace {
std::array<Vec2, 4> box_corners(const Object& o) {
  const double c = std::cos(o.yaw), s = std::sin(o.yaw);
  const Vec2 ex(c * o.half_extent.x(), s * o.half_extent.x());
  const Vec2 ey(-s * o.half_extent.y(), c * o.half_extent.y());
  return {o.center + ex + ey, o.center - ex + ey, o.center - ex - ey, o.center + ex - ey};
}
}  // namespace

Vec2 closest_on_box(const Vec2& p, const Object& o) {
  const double c = std::cos(o.yaw), s = std::sin(o.yaw);
  const Vec2 d = p - o.center;
  const double lx = c * d.x() + s * d.y(), ly = -s * d.x() + c * d.y();
  const double qx = std::clamp(lx, -o.half_extent.x(), o.half_extent.x());
  const double qy = std::clamp(ly, -o.half_extent.y(), o.half_extent.y());
  return o.center + Vec2(c * qx - s * qy, s * qx + c * qy);
}

double box_distance(const Vec2& p, const Object& o) {
  const double c = std::cos(o.yaw), s = std::sin(o.yaw);
  const Vec2 d = p - o.center;
  const double lx = std::abs(c * d.x() + s * d.y()) - o.half_extent.x();
  const double ly = std::abs(-s * d.x() + c * d.y()) - o.half_extent.y();
  const double outside = Vec2(std::max(lx, 0.0), std::max(ly, 0.0)).norm();
  return outside + std::min(std::max(lx, ly), 0.0);
}

std::vector<Segment> obstacle_segments(const Scene& scene) {
  std::vector<Segment> out;
  for (const auto& w : scene.walls) out.push_back({w.a, w.b});
  for (const auto& d : scene.doors) {
    if (d.state == DoorState::kClosed) out.push_back({d.a, d.b});
    if (d.state == DoorState::kHalfOpen) out.push_back({d.a, d.a + 0.4 * (d.b - d.a)});
  }
  for (const auto& o : scene.objects) {
    const auto c = box_corners(o);
    for (int i = 0; i < 4; ++i) out.push_back({c[i], c[(i + 1) % 4]});
  }
  return out;
}

double obstacle_distance(const Vec2& p, const std::vector<Segment>& segments) {
  double best = std::numeric_limits<double>::infinity();
  for (const auto& s : segments) best = std::min(best, segment_distance(p, s.a, s.b));
  return best;
}

Vec2 agent_repulsion(const Vec2& pos, const Vec2& e, const Vec2& other, double r_sum, double a,
                     double b, double lambda, double body_k) {
  Vec2 d = pos - other;
  double dist = d.norm();
  if (dist < 1e-6) {
    d = Vec2(1e-3, 0);
    dist = 1e-3;
  }
  const Vec2 n = d / dist;  // from the other towards me
  // phi: angle between my heading and the direction to the other (-n).
  const double cos_phi = -n.dot(e);
  const double w = lambda + (1.0 - lambda) * 0.5 * (1.0 + cos_phi);
  Vec2 f = a * std::exp((r_sum - dist) / b) * w * n;
  if (dist < r_sum) f += body_k * (r_sum - dist) * n;
  return f;
}

Vec2 anticipation_force(const Vec2& pos, const Vec2& vel, const Vec2& other, const Vec2& other_vel,
                        double r_sum, double a, double b, double horizon) {
  const Vec2 dp = pos - other;
  const Vec2 dv = vel - other_vel;
  const double dv2 = dv.squaredNorm();
  if (dv2 < 1e-6) return Vec2::Zero();
  const double t = -dp.dot(dv) / dv2;
  if (t <= 0 || t > horizon) return Vec2::Zero();  // moving apart, or too far ahead
  Vec2 d = dp + dv * t;  // separation at the closest approach
  double dist = d.norm();
  const double speed = vel.norm();
  if (dist < 1e-3) {
    // Dead ahead: step to one's own right.
    if (speed < 1e-6) return Vec2::Zero();
    d = Vec2(vel.y(), -vel.x()) / speed * 1e-3;
    dist = 1e-3;
  }
  Vec2 n = d / dist;
  // Head-on: bias the sidestep to the walker's right.
  if (speed > 0.1 && other_vel.norm() > 0.1 && vel.dot(other_vel) < 0) {
    const Vec2 right(vel.y() / speed, -vel.x() / speed);
    n = (n + 0.5 * right).normalized();
  }
  const double urgency = 1.0 - t / horizon;
  return a * urgency * std::exp((r_sum - dist) / (2 * b)) * n;
}

Vec2 wall_repulsion(const Vec2& pos, double radius, const Segment& s, double a, double b,
                    double body_k) {
  const Vec2 q = closest_on_segment(pos, s.a, s.b);
  Vec2 d = pos - q;
  double dist = d.norm();
  if (dist < 1e-6) return Vec2::Zero();
  const Vec2 n = d / dist;
  Vec2 f = a * std::exp((radius - dist) / b) * n;
  if (dist < radius) f += body_k * (radius - dist) * n;
  return f;
}

}  // namespace olivia::sim
