// A clearance loss for the TPN's trajectories (beyond the paper; PLANNER.md lever 2):
// imitation alone trains only the winning mode and lets every other mode pass through
// what the LiDAR sees. This term penalises every pose p >= 1 of every trajectory k
// that comes within `radius` of an obstacle point (the robot's footprint plus a
// margin), so that all K candidates respect obstacles and the TSM picks among safe
// ones:
//   L = weight / B * sum_i sum_k mean_{p>=1} max(0, radius - d_min(i, k, p))^2
// with d_min the distance from pose (x, y) to the nearest obstacle point of sample i.
#pragma once

#include <array>
#include <vector>

#include "olivia/model/lidar_io.hpp"
#include "olivia/model/tensor.hpp"

namespace olivia::model {

using ObstaclePoints = std::vector<std::array<float, 2>>;  // (x, y), robot frame

struct ClearanceConfig {
  float radius = 0.4f;    // m: robot radius 0.3 + 0.1 margin
  float weight = 1.0f;
  float z_min = 0.1f;     // points at or below are floor returns
  float z_max = 2.0f;
  float range = 6.0f;     // m: farther points cannot be reached in the 4 s horizon at 1 m/s + radius
  float cell = 0.1f;      // m: the 2-D grid the points are thinned to (one point per cell)
};

// The obstacle points of a cloud: z in (z_min, z_max], |x|, |y| <= range, one per
// `cell` x `cell` square (the first one seen), in a deterministic order.
ObstaclePoints obstacle_points(const PointCloud& cloud, const ClearanceConfig& config = {});

struct ClearanceResult {
  double loss = 0;
  std::vector<Mat> dtraj;  // K matrices (B, 3P)
  int violations = 0;      // poses within radius
};
// trajectories: K matrices (B, 3P) as the TPN outputs them; obstacles: B lists.
ClearanceResult clearance_loss(const std::vector<Mat>& trajectories, const std::vector<const ObstaclePoints*>& obstacles,
                               const ClearanceConfig& config = {});

}  // namespace olivia::model
