// model/src/safety.cpp: goals as robots give them, and the safety shield.
#include "olivia/model/safety.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace olivia::model {
namespace {

std::vector<Pose3> straight(double step, int n = 11, double y = 0) {
  std::vector<Pose3> p;
  for (int i = 0; i < n; ++i) p.push_back({step * i, y * i, 0});
  return p;
}

TEST(Safety, NoTrajectoryRunsPastTheGoal) {
  // The reproduced case: a goal 0.2 m ahead, a trajectory to 0.39 m.
  auto p = straight(0.039);
  ASSERT_TRUE(clamp_to_goal(p, {0.2, 0, 0, false}, {}));
  for (const auto& q : p) EXPECT_LE(q[0], 0.2 + 1e-9);
  EXPECT_NEAR(p.back()[0], 0.2, 1e-9);
  EXPECT_NEAR(p[3][0], 0.117, 1e-9);  // poses before the goal are untouched
  // A goal at the robot's own position: every pose is held there.
  auto q = straight(0.034);
  ASSERT_TRUE(clamp_to_goal(q, {0, 0, 0, false}, {}));
  for (const auto& x : q) EXPECT_NEAR(std::hypot(x[0], x[1]), 0, 1e-9);
  // A trajectory that ends short of a far goal, or passes far from it, is left alone.
  auto r = straight(0.1);
  EXPECT_FALSE(clamp_to_goal(r, {3, 0, 0, false}, {}));
  EXPECT_FALSE(clamp_to_goal(r, {0.5, 1.0, 0, false}, {}));
  EXPECT_NEAR(r.back()[0], 1.0, 1e-9);
  // Ending exactly at the goal is not a cut.
  auto e = straight(0.1);
  EXPECT_FALSE(clamp_to_goal(e, {1.0, 0, 0, false}, {}));
}

TEST(Safety, CollisionsAreFoundAlongSegmentsNotOnlyAtPoses) {
  const auto p = straight(0.4);  // poses 0.4 m apart: a point between two poses
  ShieldConfig c;
  // 0.32 m from poses 2 and 3, 0.25 m from the segment between them.
  EXPECT_EQ(first_collision(p, {{1.0f, 0.25f, 0.5f}}, c), 3);
  EXPECT_EQ(first_collision(p, {{1.0f, 0.35f, 0.5f}}, c), -1);  // 0.35 m off the path, radius 0.3
  EXPECT_EQ(first_collision(p, {{1.0f, 0.1f, 0.01f}}, c), -1);  // the floor
  EXPECT_EQ(first_collision(p, {{1.0f, 0.1f, 2.5f}}, c), -1);   // above the robot
  EXPECT_EQ(first_collision(p, {{3.0f, 0.0f, 0.5f}, {0.75f, 0.0f, 0.5f}}, c), 2);  // the earliest one
  EXPECT_EQ(first_collision(p, {}, c), -1);
}

TEST(Safety, TheShieldPicksTheBestSafeTrajectoryOrStops) {
  const std::vector<std::vector<Pose3>> trajs = {straight(0.2), straight(0.2, 11, 0.2), straight(0.2, 11, -0.2)};
  const std::vector<float> scores = {3.0f, 1.0f, 2.0f};
  const PointCloud wall_ahead = {{1.0f, 0.0f, 0.5f}};
  auto rep = shield_select(trajs, scores, 0, wall_ahead, {});
  EXPECT_TRUE(rep.replaced);
  EXPECT_FALSE(rep.stop);
  EXPECT_EQ(rep.original, 0);
  EXPECT_EQ(rep.selected, 2);  // the better-scored of the two safe ones
  EXPECT_EQ(rep.unsafe, std::vector<int>{0});
  auto safe = shield_select(trajs, scores, 0, {{-2.0f, 0.0f, 0.5f}}, {});
  EXPECT_FALSE(safe.replaced);
  EXPECT_EQ(safe.selected, 0);
  PointCloud everywhere;
  for (float y = -3; y <= 3; y += 0.1f) everywhere.push_back({0.6f, y, 0.5f});
  auto none = shield_select(trajs, scores, 0, everywhere, {});
  EXPECT_TRUE(none.stop);
  EXPECT_EQ(none.unsafe.size(), 3u);
}

TEST(Safety, GoalModes) {
  GoalConfig c;
  EXPECT_EQ(goal_report({2, 0.5, 0, false}, c).mode, GoalMode::kTrack);
  EXPECT_EQ(goal_report({-3, 0, 0, false}, c).mode, GoalMode::kTurnToGoal);
  EXPECT_EQ(goal_report({0.05, 0, 0, false}, c).mode, GoalMode::kReached);
  EXPECT_EQ(goal_report({0.05, 0, 1.0, false}, c).mode, GoalMode::kReached);  // phi not asked for
  EXPECT_EQ(goal_report({0.05, 0, 1.0, true}, c).mode, GoalMode::kAlign);
  EXPECT_EQ(goal_report({0.05, 0, 0.05, true}, c).mode, GoalMode::kReached);
  EXPECT_NEAR(goal_report({0, 2, 0, false}, c).bearing, M_PI / 2, 1e-12);
}

// Closed loop on a unicycle: the goal commands alone bring the robot to rest, turn it
// towards a goal behind and align it with phi, all within the controller's limits.
struct Unicycle {
  double x = 0, y = 0, th = 0, v = 0, w = 0;
  void step(const VelocityCommand& c, double dt) {
    v = c.v;
    w = c.omega;
    th += w * dt;
    x += v * std::cos(th) * dt;
    y += v * std::sin(th) * dt;
  }
  // A world-frame point in the robot frame.
  Goal goal_in_robot_frame(double gx, double gy, double gphi, bool has_phi) const {
    const double dx = gx - x, dy = gy - y;
    return {std::cos(th) * dx + std::sin(th) * dy, -std::sin(th) * dx + std::cos(th) * dy, gphi - th, has_phi};
  }
};

TEST(Safety, AGoalBehindIsTurnedToWithinTheLimits) {
  ControllerConfig cc;
  GoalConfig gc;
  Unicycle u;
  u.v = 0.8;  // moving forward when the goal appears behind
  int ticks = 0;
  for (; ticks < 100; ++ticks) {
    const auto g = u.goal_in_robot_frame(-3, 0.2, 0, false);
    const auto rep = goal_report(g, gc);
    if (rep.mode != GoalMode::kTurnToGoal) break;
    const auto cmd = goal_command(rep, g, u.v, u.w, cc);
    EXPECT_LE(std::abs(cmd.v - u.v), cc.a_max * cc.control_dt + 1e-9);
    EXPECT_LE(std::abs(cmd.omega - u.w), cc.alpha_max * cc.control_dt + 1e-9);
    EXPECT_LE(std::abs(cmd.omega), cc.omega_max + 1e-9);
    u.step(cmd, cc.control_dt);
  }
  EXPECT_LT(ticks, 100);
  EXPECT_LE(std::abs(goal_report(u.goal_in_robot_frame(-3, 0.2, 0, false), gc).bearing), gc.behind_angle);
  EXPECT_LT(std::hypot(u.x, u.y), 0.5);  // it turned near where it was, not a slow drift
}

TEST(Safety, AtTheGoalTheRobotAlignsWithPhiAndComesToRest) {
  ControllerConfig cc;
  GoalConfig gc;
  Unicycle u;
  u.v = 0.3;
  u.w = 0.2;
  int ticks = 0;
  for (; ticks < 200; ++ticks) {
    const auto g = u.goal_in_robot_frame(0.02, 0.0, 1.2, true);
    const auto rep = goal_report(g, gc);
    const auto cmd = goal_command(rep, g, u.v, u.w, cc);
    if (rep.reached() && std::abs(u.v) < 1e-9 && std::abs(u.w) < 1e-9) break;
    u.step(cmd, cc.control_dt);
  }
  EXPECT_LT(ticks, 200);
  EXPECT_NEAR(u.th, 1.2, gc.phi_tolerance);
  EXPECT_LT(std::hypot(u.x - 0.02, u.y), gc.reach_tolerance);
}

// Closed loop: a planner that always proposes a straight line at 1 m/s (as the TPN did
// for a goal 0.2 m ahead: poses to 0.39 m), cut at the goal, tracked by the PID and
// handed to the goal command once reached. The robot never passes the goal by more than
// the tolerance and comes to rest.
TEST(Safety, AGoalJustAheadIsNotOvershotInClosedLoop) {
  ControllerConfig cc;
  GoalConfig gc;
  Unicycle u;
  double furthest = 0;
  int ticks = 0;
  for (; ticks < 300; ++ticks) {
    const auto g = u.goal_in_robot_frame(0.2, 0.0, 0, false);
    const auto rep = goal_report(g, gc);
    if (rep.reached() && std::abs(u.v) < 1e-9 && std::abs(u.w) < 1e-9) break;
    VelocityCommand cmd;
    if (rep.mode == GoalMode::kTrack) {
      auto poses = straight(0.4);  // 0.4 s apart at 1 m/s
      clamp_to_goal(poses, g, gc);
      cmd = pid_follow(poses, 0.4, {0, 0, 0}, 0.0, u.v, u.w, cc, nullptr);
    } else {
      cmd = goal_command(rep, g, u.v, u.w, cc);
    }
    u.step(cmd, cc.control_dt);
    furthest = std::max(furthest, u.x);
  }
  EXPECT_LT(ticks, 300) << "never came to rest";
  EXPECT_LE(furthest, 0.2 + gc.reach_tolerance);
  EXPECT_LT(std::hypot(u.x - 0.2, u.y), gc.reach_tolerance);
  // Without the cut, the same loop runs far past it: the test can fail.
  Unicycle free;
  for (int i = 0; i < 20; ++i) {
    free.step(pid_follow(straight(0.4), 0.4, {0, 0, 0}, 0.0, free.v, free.w, cc, nullptr), cc.control_dt);
  }
  EXPECT_GT(free.x, 0.2 + gc.reach_tolerance);
}

}  // namespace
}  // namespace olivia::model
