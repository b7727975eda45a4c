#include "olivia/model/safety.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace olivia::model {

namespace {

constexpr double kPi = 3.14159265358979323846;

double wrap(double a) {
  while (a > kPi) a -= 2 * kPi;
  while (a < -kPi) a += 2 * kPi;
  return a;
}

// Squared distance from (px, py) to the segment a-b, and the segment parameter there.
double segment_distance2(double ax, double ay, double bx, double by, double px, double py, double* u_out) {
  const double dx = bx - ax, dy = by - ay;
  const double len2 = dx * dx + dy * dy;
  double u = len2 > 0 ? ((px - ax) * dx + (py - ay) * dy) / len2 : 0.0;
  u = std::clamp(u, 0.0, 1.0);
  if (u_out) *u_out = u;
  const double cx = ax + u * dx - px, cy = ay + u * dy - py;
  return cx * cx + cy * cy;
}

}  // namespace

bool clamp_to_goal(std::vector<Pose3>& poses, const Goal& goal, const GoalConfig& config) {
  if (poses.size() < 2) return false;
  double best = std::numeric_limits<double>::infinity(), best_u = 0;
  std::size_t best_seg = 0;
  for (std::size_t i = 0; i + 1 < poses.size(); ++i) {
    double u = 0;
    const double d2 = segment_distance2(poses[i][0], poses[i][1], poses[i + 1][0], poses[i + 1][1], goal.x, goal.y, &u);
    if (d2 < best) {
      best = d2;
      best_u = u;
      best_seg = i;
    }
  }
  if (std::sqrt(best) > config.reach_tolerance) return false;
  // Already ends there: nothing past the goal.
  if (best_seg + 2 == poses.size() && best_u >= 1.0) return false;
  const auto& a = poses[best_seg];
  const auto& b = poses[best_seg + 1];
  const double heading = std::hypot(b[0] - a[0], b[1] - a[1]) > 1e-6 ? std::atan2(b[1] - a[1], b[0] - a[0]) : a[2];
  const Pose3 at_goal{goal.x, goal.y, heading};
  for (std::size_t j = best_seg + 1; j < poses.size(); ++j) poses[j] = at_goal;
  return true;
}

int first_collision(const std::vector<Pose3>& poses, const PointCloud& cloud, const ShieldConfig& config) {
  if (poses.size() < 2 || cloud.empty()) return -1;
  const double r = config.robot_radius, r2 = r * r;
  double lo_x = poses[0][0], hi_x = lo_x, lo_y = poses[0][1], hi_y = lo_y;
  for (const auto& p : poses) {
    lo_x = std::min(lo_x, p[0]);
    hi_x = std::max(hi_x, p[0]);
    lo_y = std::min(lo_y, p[1]);
    hi_y = std::max(hi_y, p[1]);
  }
  lo_x -= r;
  hi_x += r;
  lo_y -= r;
  hi_y += r;
  int first = -1;
  for (const auto& q : cloud) {
    if (q[2] < config.min_z || q[2] > config.max_z) continue;
    if (q[0] < lo_x || q[0] > hi_x || q[1] < lo_y || q[1] > hi_y) continue;
    const int limit = first < 0 ? static_cast<int>(poses.size()) - 1 : first - 1;
    for (int i = 0; i < limit; ++i) {
      const auto& a = poses[static_cast<std::size_t>(i)];
      const auto& b = poses[static_cast<std::size_t>(i) + 1];
      if (segment_distance2(a[0], a[1], b[0], b[1], q[0], q[1], nullptr) <= r2) {
        first = i + 1;
        break;
      }
    }
  }
  return first;
}

ShieldReport shield_select(const std::vector<std::vector<Pose3>>& trajectories, const std::vector<float>& scores,
                           int selected, const PointCloud& cloud, const ShieldConfig& config) {
  ShieldReport rep;
  rep.enabled = true;
  rep.original = selected;
  rep.selected = selected;
  std::vector<bool> safe(trajectories.size());
  for (std::size_t k = 0; k < trajectories.size(); ++k) {
    safe[k] = first_collision(trajectories[k], cloud, config) < 0;
    if (!safe[k]) rep.unsafe.push_back(static_cast<int>(k));
  }
  if (selected >= 0 && static_cast<std::size_t>(selected) < safe.size() && safe[static_cast<std::size_t>(selected)]) {
    return rep;
  }
  int best = -1;
  for (std::size_t k = 0; k < trajectories.size(); ++k) {
    if (safe[k] && (best < 0 || scores[k] > scores[static_cast<std::size_t>(best)])) best = static_cast<int>(k);
  }
  if (best < 0) {
    rep.stop = true;
  } else {
    rep.replaced = true;
    rep.selected = best;
  }
  return rep;
}

const char* goal_mode_name(GoalMode m) {
  switch (m) {
    case GoalMode::kTrack: return "track";
    case GoalMode::kTurnToGoal: return "turn_to_goal";
    case GoalMode::kAlign: return "align";
    case GoalMode::kReached: return "reached";
  }
  return "track";
}

GoalReport goal_report(const Goal& goal, const GoalConfig& config) {
  GoalReport r;
  r.distance = std::hypot(goal.x, goal.y);
  r.bearing = r.distance > 1e-9 ? std::atan2(goal.y, goal.x) : 0.0;
  if (r.distance <= config.reach_tolerance) {
    r.mode = goal.has_phi && std::abs(wrap(goal.phi)) > config.phi_tolerance ? GoalMode::kAlign : GoalMode::kReached;
  } else if (std::abs(r.bearing) > config.behind_angle) {
    r.mode = GoalMode::kTurnToGoal;
  }
  return r;
}

VelocityCommand goal_command(const GoalReport& report, const Goal& goal, double v_now, double omega_now,
                             const ControllerConfig& config) {
  VelocityCommand want{0, 0};
  if (report.mode == GoalMode::kTurnToGoal) want.omega = config.kp_w * report.bearing;
  if (report.mode == GoalMode::kAlign) want.omega = config.kp_w * wrap(goal.phi);
  return limit_velocity(want, v_now, omega_now, config);
}

}  // namespace olivia::model
