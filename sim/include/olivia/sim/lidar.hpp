// The robot's 3-D LiDAR, ray-cast on the same scene the camera sees: a spinning
// multi-beam sensor (Velodyne VLP-16-like by default: 16 beams over +-15 degrees,
// 1 degree azimuth steps, 0.1 to 20 m) that returns walls, closed and half-open
// doors, objects (boxes with height, their tops too), people (their legs, torso,
// arms and head as cylinders), standing signs and the floor. Gaussian range noise
// and random dropouts, both seeded.
//
// Points are in the robot frame: origin at the robot's centre on the floor,
// x forward, y left, z up (so floor returns have z near 0), metres.
#pragma once

#include <cstdint>

#include "olivia/model/lidar_io.hpp"
#include "olivia/sim/scene.hpp"

namespace olivia::sim {

struct LidarConfig {
  int beams = 16;                   // elevation channels, evenly spaced
  double elevation_min_deg = -15;   // lowest beam
  double elevation_max_deg = 15;    // highest beam
  double azimuth_resolution_deg = 1.0;
  double azimuth_fov_deg = 360;     // centred on the robot's heading
  double min_range = 0.1;           // m
  double max_range = 20;            // m
  double mount_height = 0.45;       // m above the floor
  double mount_forward = 0.0;       // m ahead of the robot's centre
  double range_noise_sigma = 0.01;  // m, Gaussian
  double dropout = 0.02;            // probability that a return is lost
  bool floor_returns = true;        // beams that reach the floor return a point
  void validate() const;            // throws SimError(kInvalidArgument) naming the field
};

// One sweep. The same (scene, config, seed) always gives the same points.
model::PointCloud simulate_lidar(const Scene& scene, const LidarConfig& config = {},
                                 std::uint64_t seed = 0);
// A seed for a frame: mixes the scene's seed and time, so every frame differs.
std::uint64_t lidar_seed(const Scene& scene);

}  // namespace olivia::sim
