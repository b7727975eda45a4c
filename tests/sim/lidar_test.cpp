// Tests for sim/src/lidar.cpp: geometry of returns, the robot frame, noise,
// dropouts, occlusion and determinism.
#include "olivia/sim/lidar.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace olivia::sim {
namespace {

Scene box_room(double ahead) {
  // A wall `ahead` metres in front of the robot (world frame: robot at (10, 5) facing +y).
  Scene s;
  s.robot.pose = {10, 5, M_PI / 2};
  s.walls.push_back({{0, 5 + ahead}, {20, 5 + ahead}, 2.5, {}});
  return s;
}

TEST(Lidar, WallAtKnownDistance) {
  LidarConfig cfg;
  cfg.range_noise_sigma = 0.01;
  cfg.dropout = 0;
  cfg.floor_returns = false;
  const auto pts = simulate_lidar(box_room(5.0), cfg, 1);
  ASSERT_FALSE(pts.empty());
  int ahead = 0;
  for (const auto& p : pts) {
    // Every return is on the wall plane x = 5 in the robot frame (within noise).
    const double a = std::atan2(p[1], p[0]);
    const double r = std::sqrt(p[0] * p[0] + p[1] * p[1] + (p[2] - cfg.mount_height) * (p[2] - cfg.mount_height));
    const double expect_x = 5.0;
    EXPECT_NEAR(p[0], expect_x, 0.05 + 0.05 * std::abs(std::tan(a)) * 0 + 5 * cfg.range_noise_sigma * r / 5.0)
        << "azimuth " << a;
    EXPECT_GE(p[2], -0.05f);
    EXPECT_LE(p[2], 2.5f + 0.05f);
    if (std::abs(p[1]) < 0.1) ++ahead;
  }
  // Straight ahead: every beam that stays below the wall top returns.
  EXPECT_GE(ahead, 16);
}

TEST(Lidar, PointsAreInTheRobotFrame) {
  // A wall on the robot's left (world +x side when facing +y is the right; left is -x).
  Scene s;
  s.robot.pose = {10, 5, M_PI / 2};
  s.walls.push_back({{8, -10}, {8, 20}, 2.5, {}});  // 2 m to the left
  LidarConfig cfg;
  cfg.dropout = 0;
  cfg.floor_returns = false;
  const auto pts = simulate_lidar(s, cfg, 2);
  ASSERT_FALSE(pts.empty());
  for (const auto& p : pts) EXPECT_NEAR(p[1], 2.0, 0.06);
}

TEST(Lidar, FloorReturnsAreAtFloorHeight) {
  Scene s;  // empty world: only the floor
  LidarConfig cfg;
  cfg.dropout = 0;
  cfg.range_noise_sigma = 0;
  const auto pts = simulate_lidar(s, cfg, 3);
  // 7 descending beams reach the floor within 20 m (-1 degree lands at 25.8 m).
  EXPECT_EQ(pts.size(), 7u * 360u);
  for (const auto& p : pts) EXPECT_NEAR(p[2], 0.0, 1e-4);
  // The lowest beam lands at h / tan(15 deg).
  double min_r = 1e9;
  for (const auto& p : pts) min_r = std::min(min_r, std::hypot(double(p[0]), double(p[1])));
  EXPECT_NEAR(min_r, cfg.mount_height / std::tan(15 * M_PI / 180), 1e-3);
}

TEST(Lidar, PeopleAndObjectsReturnAndOcclude) {
  Scene s;
  Person p;
  p.pos = {3, 0};
  p.height = 1.7;
  s.people.push_back(p);
  Object o;
  o.center = {0, -3};
  o.half_extent = {0.4, 0.4};
  o.height = 0.3;  // low: only the descending beams see it, some on its top
  s.objects.push_back(o);
  LidarConfig cfg;
  cfg.dropout = 0;
  cfg.range_noise_sigma = 0;
  cfg.floor_returns = false;
  const auto pts = simulate_lidar(s, cfg, 4);
  int person = 0, object = 0, object_top = 0;
  for (const auto& q : pts) {
    if (std::hypot(q[0] - 3.0, q[1] - 0.0) < 0.45) ++person;
    if (std::abs(q[0]) < 0.41 && std::abs(q[1] + 3.0) < 0.41) {
      ++object;
      EXPECT_LE(q[2], 0.3 + 1e-4);
      object_top += std::abs(q[2] - 0.3) < 1e-3;
    }
  }
  EXPECT_GT(person, 30);
  EXPECT_GT(object, 5);
  EXPECT_GT(object_top, 0);
  // Nothing is returned from behind the person (the shadow).
  for (const auto& q : pts) EXPECT_FALSE(q[0] > 3.5 && std::abs(q[1]) < 0.05) << q[0] << "," << q[1];
}

TEST(Lidar, ClosedDoorsBlockOpenDoorsDoNot) {
  Scene s;
  s.walls.push_back({{4, -5}, {4, -0.5}, 2.5, {}});
  s.walls.push_back({{4, 0.5}, {4, 5}, 2.5, {}});
  s.walls.push_back({{8, -5}, {8, 5}, 2.5, {}});
  Door d;
  d.a = {4, -0.5};
  d.b = {4, 0.5};
  d.state = DoorState::kClosed;
  s.doors.push_back(d);
  LidarConfig cfg;
  cfg.dropout = 0;
  cfg.floor_returns = false;
  cfg.azimuth_fov_deg = 6;
  cfg.azimuth_resolution_deg = 0.5;
  auto max_x = [&] {
    double m = 0;
    for (const auto& q : simulate_lidar(s, cfg, 5)) m = std::max(m, double(q[0]));
    return m;
  };
  EXPECT_LT(max_x(), 4.2);
  s.doors[0].state = DoorState::kOpen;
  EXPECT_GT(max_x(), 7.8);
}

TEST(Lidar, NoiseAndDropoutsAreSeeded) {
  LidarConfig cfg;
  cfg.dropout = 0.2;
  cfg.range_noise_sigma = 0.05;
  const Scene s = box_room(5.0);
  const auto a = simulate_lidar(s, cfg, 7), b = simulate_lidar(s, cfg, 7), c = simulate_lidar(s, cfg, 8);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  cfg.dropout = 0;
  const auto full = simulate_lidar(s, cfg, 7);
  const double kept = double(a.size()) / double(full.size());
  EXPECT_NEAR(kept, 0.8, 0.03);
  // Noise spread on the wall straight ahead.
  cfg.range_noise_sigma = 0.05;
  double s1 = 0, s2 = 0;
  int n = 0;
  for (const auto& q : simulate_lidar(s, cfg, 9)) {
    if (q[2] < 0.05 || std::abs(q[1]) > 0.3) continue;
    s1 += q[0];
    s2 += q[0] * q[0];
    ++n;
  }
  ASSERT_GT(n, 20);
  const double sd = std::sqrt(s2 / n - (s1 / n) * (s1 / n));
  EXPECT_GT(sd, 0.02);
  EXPECT_LT(sd, 0.09);
  LidarConfig bad;
  bad.dropout = 1.5;
  EXPECT_THROW(simulate_lidar(s, bad), SimError);
}

TEST(Lidar, RangeLimits) {
  LidarConfig cfg;
  cfg.dropout = 0;
  cfg.floor_returns = false;
  EXPECT_TRUE(simulate_lidar(box_room(25.0), cfg, 1).empty());  // beyond 20 m
  cfg.max_range = 30;
  EXPECT_FALSE(simulate_lidar(box_room(25.0), cfg, 1).empty());
}

}  // namespace
}  // namespace olivia::sim
