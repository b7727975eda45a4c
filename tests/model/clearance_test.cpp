// The clearance loss (model/clearance.hpp): which points count as obstacles, that
// only poses within the radius are penalised (every mode, not only a winner), and
// the gradient against finite differences.
#include <gtest/gtest.h>

#include "grad_check.hpp"
#include "olivia/model/clearance.hpp"
#include "olivia/model/error.hpp"

namespace om = olivia::model;
using olivia::test::grad_matches;
using olivia::test::numeric_grad;
using om::Mat;

TEST(Clearance, ObstaclePointsDropTheFloorFarPointsAndDuplicatesInACell) {
  const om::PointCloud cloud = {{1.0f, 0.0f, 0.02f},   // floor
                                {1.0f, 0.0f, 0.5f},    // a leg
                                {1.02f, 0.03f, 0.9f},  // the same 10 cm cell
                                {1.0f, 0.5f, 0.5f},
                                {9.0f, 0.0f, 0.5f},    // out of range
                                {2.0f, 0.0f, 2.5f}};   // above z_max
  const auto pts = om::obstacle_points(cloud);
  ASSERT_EQ(pts.size(), 2u);
  EXPECT_FLOAT_EQ(pts[0][0], 1.0f);
  EXPECT_FLOAT_EQ(pts[0][1], 0.0f);
  EXPECT_FLOAT_EQ(pts[1][1], 0.5f);
}

TEST(Clearance, PenalisesEveryModeOnlyWithinTheRadius) {
  const int P = 3;
  // Poses along x; one obstacle point at (1, 0.1).
  Mat through = Mat::Zero(1, 3 * P), clear = Mat::Zero(1, 3 * P);
  through << 0, 0, 0, 1, 0, 0, 2, 0, 0;
  clear << 0, 0, 0, 1, 1, 0, 2, 1, 0;
  const om::ObstaclePoints obs = {{1.0f, 0.1f}};
  om::ClearanceConfig c;
  c.radius = 0.4f;
  const auto r = om::clearance_loss({clear, through, through}, {&obs}, c);
  // Two modes pass 0.1 m from the point at pose 1: (0.4 - 0.1)^2 / (P - 1) each.
  EXPECT_NEAR(r.loss, 2 * 0.09 / 2, 1e-6);
  EXPECT_EQ(r.violations, 2);
  EXPECT_EQ(r.dtraj[0].cwiseAbs().sum(), 0.0f);
  // The gradient pushes pose 1 away from the point (descent moves y down).
  EXPECT_GT(r.dtraj[1](0, 4), 0.0f);
  EXPECT_EQ(r.dtraj[1](0, 3), 0.0f);
  // No obstacles, no loss.
  const om::ObstaclePoints none;
  EXPECT_EQ(om::clearance_loss({through}, {&none}, c).loss, 0.0);
  EXPECT_THROW(om::clearance_loss({through}, {&obs, &obs}, c), om::ModelError);
}

TEST(Clearance, Gradient) {
  const int B = 2, P = 4;
  // Trajectories near a cloud of points, none exactly on a pose (d > 0 everywhere).
  std::vector<Mat> t;
  for (int k = 0; k < 3; ++k) {
    Mat m(B, 3 * P);
    for (int i = 0; i < B; ++i)
      for (int p = 0; p < P; ++p) {
        m(i, 3 * p) = 0.5f * static_cast<float>(p);
        m(i, 3 * p + 1) = 0.13f * static_cast<float>(k) - 0.11f * static_cast<float>(i) + 0.02f * static_cast<float>(p);
        m(i, 3 * p + 2) = 0.0f;
      }
    t.push_back(m);
  }
  const om::ObstaclePoints a = {{0.55f, 0.2f}, {1.05f, -0.15f}, {1.4f, 0.3f}};
  const om::ObstaclePoints b = {{0.9f, 0.05f}, {1.6f, -0.2f}};
  const std::vector<const om::ObstaclePoints*> obs = {&a, &b};
  om::ClearanceConfig c;
  c.weight = 2.0f;
  const auto r = om::clearance_loss(t, obs, c);
  ASSERT_GT(r.violations, 4);
  for (int k = 0; k < 3; ++k) {
    auto f = [&] { return om::clearance_loss(t, obs, c).loss; };
    EXPECT_TRUE(grad_matches(r.dtraj[k], numeric_grad(t[k], f, 1e-3f), 1e-2)) << k;
  }
}
