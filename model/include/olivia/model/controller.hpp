// Navigation Controller (paper IV-D): a PID controller that follows the selected
// trajectory tau* and gives (v, omega) within the robot's velocity and
// acceleration limits. Free functions (navigation2 style), no hidden state: the
// caller keeps PidState between control ticks.
#pragma once

#include <array>
#include <vector>

namespace olivia::model {

struct ControllerConfig {
  double v_max = 1.0;          // m/s (Jackal-like)
  double v_min = 0.0;          // m/s
  double omega_max = 1.5;      // rad/s
  double a_max = 1.0;          // m/s^2
  double alpha_max = 3.0;      // rad/s^2
  double control_dt = 0.1;     // s between control ticks (acceleration limits)
  double lookahead = 0.8;      // s ahead on the trajectory to track
  // PID gains: linear on the along-track error (m), angular on the heading error (rad).
  double kp_v = 1.0, ki_v = 0.0, kd_v = 0.05;
  double kp_w = 2.0, ki_w = 0.0, kd_w = 0.05;
  double integral_limit = 1.0;
};

struct PidState {
  double int_v = 0, int_w = 0;
  double prev_ev = 0, prev_ew = 0;
  bool has_prev = false;
};

struct VelocityCommand {
  double v = 0, omega = 0;
};

using Pose3 = std::array<double, 3>;  // x, y, phi in the robot frame of the plan

// The pose on `poses` (dt apart, pose 0 at time 0) at time t, linearly
// interpolated (phi along the shorter arc); held at the last pose after the end.
Pose3 trajectory_pose_at(const std::vector<Pose3>& poses, double dt, double t);

// Clamps (v, omega) to the limits, and their change from (v_now, omega_now) to
// a_max / alpha_max times control_dt.
VelocityCommand limit_velocity(const VelocityCommand& desired, double v_now, double omega_now,
                               const ControllerConfig& config);

// One control tick. `robot` is the robot's current pose in the plan's frame
// (0, 0, 0 right after planning), `elapsed` the time since the plan was made.
// Target = the trajectory pose at elapsed + lookahead expressed in the robot
// frame; feed-forward v = the trajectory's speed there; errors: along-track
// e_v = target x - v_ff * lookahead, heading e_w = atan2(target y, target x)
// (the target heading when the target is within 5 cm). PID on both, then
// limit_velocity. `state` may be nullptr (a stateless P+feed-forward tick).
VelocityCommand pid_follow(const std::vector<Pose3>& poses, double dt, const Pose3& robot,
                           double elapsed, double v_now, double omega_now,
                           const ControllerConfig& config, PidState* state);

}  // namespace olivia::model
