// Navigation Controller (paper IV-D): PID tracking of tau* within the limits.
#include "olivia/model/controller.hpp"

#include <algorithm>
#include <cmath>

namespace olivia::model {
namespace {
double wrap(double a) { return std::atan2(std::sin(a), std::cos(a)); }
}  // namespace

Pose3 trajectory_pose_at(const std::vector<Pose3>& poses, double dt, double t) {
  if (poses.empty()) return {0, 0, 0};
  if (t <= 0) return poses.front();
  const double f = t / dt;
  const auto i = static_cast<std::size_t>(f);
  if (i + 1 >= poses.size()) return poses.back();
  const double a = f - static_cast<double>(i);
  const Pose3& p = poses[i];
  const Pose3& q = poses[i + 1];
  return {p[0] + a * (q[0] - p[0]), p[1] + a * (q[1] - p[1]), p[2] + a * wrap(q[2] - p[2])};
}

VelocityCommand limit_velocity(const VelocityCommand& d, double v_now, double omega_now,
                               const ControllerConfig& c) {
  VelocityCommand r;
  const double dv = c.a_max * c.control_dt, dw = c.alpha_max * c.control_dt;
  r.v = std::clamp(d.v, v_now - dv, v_now + dv);
  r.v = std::clamp(r.v, c.v_min, c.v_max);
  r.omega = std::clamp(d.omega, omega_now - dw, omega_now + dw);
  r.omega = std::clamp(r.omega, -c.omega_max, c.omega_max);
  return r;
}

VelocityCommand pid_follow(const std::vector<Pose3>& poses, double dt, const Pose3& robot,
                           double elapsed, double v_now, double omega_now,
                           const ControllerConfig& c, PidState* state) {
  const Pose3 tw = trajectory_pose_at(poses, dt, elapsed + c.lookahead);
  const Pose3 a = trajectory_pose_at(poses, dt, elapsed + c.lookahead - 0.5 * dt);
  const Pose3 b = trajectory_pose_at(poses, dt, elapsed + c.lookahead + 0.5 * dt);
  const double v_ff = std::hypot(b[0] - a[0], b[1] - a[1]) / dt;
  // Target in the robot frame.
  const double cx = std::cos(robot[2]), sx = std::sin(robot[2]);
  const double gx = tw[0] - robot[0], gy = tw[1] - robot[1];
  const double tx = cx * gx + sx * gy, ty = -sx * gx + cx * gy;
  const double e_v = tx - v_ff * c.lookahead;
  const double e_w = std::hypot(tx, ty) < 0.05 ? wrap(tw[2] - robot[2]) : std::atan2(ty, tx);
  double iv = 0, iw = 0, dv = 0, dw = 0;
  if (state) {
    state->int_v = std::clamp(state->int_v + e_v * c.control_dt, -c.integral_limit, c.integral_limit);
    state->int_w = std::clamp(state->int_w + e_w * c.control_dt, -c.integral_limit, c.integral_limit);
    iv = state->int_v;
    iw = state->int_w;
    if (state->has_prev) {
      dv = (e_v - state->prev_ev) / c.control_dt;
      dw = (e_w - state->prev_ew) / c.control_dt;
    }
    state->prev_ev = e_v;
    state->prev_ew = e_w;
    state->has_prev = true;
  }
  VelocityCommand d;
  d.v = v_ff + c.kp_v * e_v + c.ki_v * iv + c.kd_v * dv;
  d.omega = c.kp_w * e_w + c.ki_w * iw + c.kd_w * dw;
  // Do not drive fast while pointing away from the target.
  d.v *= std::max(0.0, std::cos(e_w));
  return limit_velocity(d, v_now, omega_now, c);
}

}  // namespace olivia::model
