// The metrics on hand-computed cases.
#include <gtest/gtest.h>

#include <cmath>

#include "olivia/sim/metrics.hpp"

namespace olivia::sim {
namespace {

Trajectory line(double step_x, double y = 0) {
  Trajectory t{};
  for (int i = 0; i < 11; ++i) t[i] = {i * step_x, i == 0 ? 0.0 : y, 0};
  return t;
}

TEST(Metrics, MseIsMeanSquaredDistanceOverTheTenFuturePoses) {
  const Trajectory a = line(0.4);
  EXPECT_DOUBLE_EQ(trajectory_mse(a, a), 0.0);
  // Offset laterally by 0.5 m at every future pose: mean of 0.25.
  EXPECT_NEAR(trajectory_mse(line(0.4, 0.5), a), 0.25, 1e-12);
  // Pose i shifted by i * 0.1 m along x: mean of (0.1 i)^2 for i = 1..10 = 0.01 * 385 / 10.
  EXPECT_NEAR(trajectory_mse(line(0.5), line(0.4)), 0.385, 1e-12);
  // Pose 0 does not count.
  Trajectory b = a;
  b[0].x = 100;
  EXPECT_DOUBLE_EQ(trajectory_mse(b, a), 0.0);
}

TEST(Metrics, HausdorffIsSymmetricAndMatchesHandCases) {
  const std::vector<Vec2> a = {{0, 0}, {1, 0}};
  const std::vector<Vec2> b = {{0, 0}, {1, 0}, {1, 2}};
  // From b to a the point (1, 2) is 2 m from (1, 0); from a to b everything is 0.
  EXPECT_DOUBLE_EQ(hausdorff(a, b), 2.0);
  EXPECT_DOUBLE_EQ(hausdorff(b, a), 2.0);
  EXPECT_DOUBLE_EQ(hausdorff(a, a), 0.0);
  EXPECT_DOUBLE_EQ(hausdorff({}, a), 0.0);
  // Two parallel lines 0.3 m apart (pose 0 shared at the origin): 0.3.
  EXPECT_NEAR(trajectory_hausdorff(line(0.4, 0.3), line(0.4)), 0.3, 1e-12);
  // A stop (all poses at the origin) against a 4 m line: 4 m.
  EXPECT_NEAR(trajectory_hausdorff(line(0.0), line(0.4)), 4.0, 1e-12);
}

TEST(Metrics, PathLengthAndJerk) {
  EXPECT_DOUBLE_EQ(path_length({{0, 0}, {3, 4}, {3, 5}}), 6.0);
  EXPECT_DOUBLE_EQ(path_length({}), 0.0);
  // Constant velocity has no jerk.
  std::vector<Vec2> cv;
  for (int i = 0; i < 20; ++i) cv.emplace_back(0.1 * i, 0);
  EXPECT_NEAR(rms_jerk(cv, 0.1), 0.0, 1e-9);
  // Constant acceleration has no jerk either.
  std::vector<Vec2> ca;
  for (int i = 0; i < 20; ++i) ca.emplace_back(0.5 * 0.01 * i * i, 0);
  EXPECT_NEAR(rms_jerk(ca, 0.1), 0.0, 1e-6);
  // x = t^3 / 6 has jerk 1 everywhere: third differences give exactly 1.
  std::vector<Vec2> cj;
  for (int i = 0; i < 20; ++i) {
    const double t = 0.1 * i;
    cj.emplace_back(t * t * t / 6.0, 0);
  }
  EXPECT_NEAR(rms_jerk(cj, 0.1), 1.0, 1e-6);
}

TEST(Metrics, PsvCountsSecondsUnderTheThreshold) {
  PsvAccumulator psv25{0.25}, psv50{0.5};
  const double gaps[] = {1.0, 0.4, 0.3, 0.2, 0.1, 0.6};
  for (double g : gaps) {
    psv25.add(g, 0.1);
    psv50.add(g, 0.1);
  }
  EXPECT_NEAR(psv25.seconds, 0.2, 1e-12);  // 0.2 and 0.1
  EXPECT_NEAR(psv50.seconds, 0.4, 1e-12);  // 0.4, 0.3, 0.2, 0.1
}

TEST(Metrics, MeanStd) {
  const MeanStd m = mean_std({1, 2, 3, 4});
  EXPECT_DOUBLE_EQ(m.mean, 2.5);
  EXPECT_NEAR(m.stddev, std::sqrt(1.25), 1e-12);
  EXPECT_DOUBLE_EQ(mean_std({}).mean, 0.0);
}

}  // namespace
}  // namespace olivia::sim
