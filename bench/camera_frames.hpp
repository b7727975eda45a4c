// Camera frames and LiDAR scans of a robot's real sensor sizes, from the sim, for the
// benchmarks: bench/pipeline_bench.cpp (BM_PlanFrame, in process) and bench/make_frames.cpp
// (plan bodies for the many-robots load run, bench/load/robots.sh FRAMES=...).
//
// A frame of width x height from the sim camera in `narrow_hallway` (PNG, or JPEG at
// `jpeg_quality`) and `points` LiDAR points from a `beams`-channel scan (~points rays:
// 2048 azimuth steps for 64 and 128 beams at 130k / 260k points, as Ouster/Velodyne-class
// sensors), padded with floor-level points (z = 0.05 m, x and y in [-8, 8] m) if short,
// encoded as the daemon's "xyz_f32" bytes. noise_sigma > 0 replaces the camera's sensor
// noise (1.5 grey levels): 6 gives a 1080p JPEG of a real camera's size in bytes.
#pragma once

#include <array>
#include <cstdint>
#include <random>
#include <string>

#include "olivia/model/lidar_io.hpp"
#include "olivia/sim/camera.hpp"
#include "olivia/sim/lidar.hpp"
#include "olivia/sim/route.hpp"
#include "olivia/sim/scenarios.hpp"

namespace olivia::bench {

struct CameraFrame {
  std::string image;      // PNG or JPEG bytes
  std::string lidar_xyz;  // float32 xyz triples, the daemon's "xyz_f32" format
  std::array<double, 3> goal{};  // the scene's goal in the robot frame (x, y, phi), as the data set writes it
};

inline CameraFrame make_camera_frame(int width, int height, bool jpeg, int beams, std::size_t points,
                                     double noise_sigma = 0, std::uint64_t world_seed = 3,
                                     int jpeg_quality = 90) {
  const sim::World w = sim::make_world("narrow_hallway", world_seed);
  sim::CameraConfig cc;
  cc.width = width;
  cc.height = height;
  if (width > 640) cc.supersample = 1;  // set-up time only; the sensor noise stays
  if (noise_sigma > 0) cc.noise_sigma = noise_sigma;
  const auto frame = sim::render_camera(w.scene(), cc);
  CameraFrame out;
  out.image = jpeg ? sim::encode_jpeg(frame, jpeg_quality) : sim::encode_png(frame);
  sim::LidarConfig lc;
  lc.beams = beams;
  lc.azimuth_resolution_deg =
      360.0 * static_cast<double>(beams) / static_cast<double>(points);  // ~points rays
  model::PointCloud cloud = sim::simulate_lidar(w.scene(), lc, 1);
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-8, 8);
  while (cloud.size() < points) cloud.push_back({u(rng), u(rng), 0.05f});
  cloud.resize(points);
  out.lidar_xyz = model::encode_xyz_f32(cloud);
  out.goal = sim::goal_in_robot_frame(w.scene().robot.pose, w.scene().goal, w.info().route);
  return out;
}

}  // namespace olivia::bench
