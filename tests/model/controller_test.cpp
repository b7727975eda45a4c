// Navigation controller (PID, model/src/controller.cpp): limits and tracking.
#include <gtest/gtest.h>

#include <cmath>

#include "olivia/model/controller.hpp"

namespace om = olivia::model;

namespace {
std::vector<om::Pose3> arc(double v, double w, double dt = 0.4) {
  std::vector<om::Pose3> p{{0, 0, 0}};
  for (int i = 1; i <= 10; ++i) {
    om::Pose3 q = p.back();
    q[0] += v * dt * std::cos(q[2]);
    q[1] += v * dt * std::sin(q[2]);
    q[2] += w * dt;
    p.push_back(q);
  }
  return p;
}
}  // namespace

TEST(Controller, RespectsLimits) {
  om::ControllerConfig c;
  const auto fast = arc(3.0, 0.0);
  auto cmd = om::pid_follow(fast, 0.4, {0, 0, 0}, 0, 1.0, 0, c, nullptr);
  EXPECT_LE(cmd.v, c.v_max + 1e-9);
  cmd = om::pid_follow(fast, 0.4, {0, 0, 0}, 0, 0.0, 0, c, nullptr);
  EXPECT_LE(cmd.v, c.a_max * c.control_dt + 1e-9);  // acceleration from standstill
  const auto sharp = arc(0.5, 3.0);
  cmd = om::pid_follow(sharp, 0.4, {0, 0, 0}, 0, 0.5, 1.5, c, nullptr);
  EXPECT_LE(std::abs(cmd.omega), c.omega_max + 1e-9);
  EXPECT_GT(cmd.omega, 0);  // a left arc turns left
}

TEST(Controller, TracksAnArcInClosedLoop) {
  om::ControllerConfig c;
  const auto ref = arc(0.6, 0.4);
  om::Pose3 x{0, 0, 0};
  double v = 0.6, w = 0.4;
  om::PidState st;
  for (int i = 0; i < 30; ++i) {  // 3 s at 10 Hz
    const auto cmd = om::pid_follow(ref, 0.4, x, i * c.control_dt, v, w, c, &st);
    v = cmd.v;
    w = cmd.omega;
    x[0] += v * c.control_dt * std::cos(x[2]);
    x[1] += v * c.control_dt * std::sin(x[2]);
    x[2] += w * c.control_dt;
  }
  const om::Pose3 want = om::trajectory_pose_at(ref, 0.4, 3.0);
  EXPECT_LT(std::hypot(x[0] - want[0], x[1] - want[1]), 0.25);
}

TEST(Controller, LimitVelocityClamps) {
  om::ControllerConfig c;
  const auto r = om::limit_velocity({5.0, -5.0}, 0.0, 0.0, c);
  EXPECT_NEAR(r.v, 0.1, 1e-12);
  EXPECT_NEAR(r.omega, -0.3, 1e-12);
  const auto p = om::trajectory_pose_at(arc(1.0, 0.0), 0.4, 0.2);
  EXPECT_NEAR(p[0], 0.2, 1e-12);
}
