// A top-down picture of a scene for people to look at (`olivia sim render`):
// walls, doors (closed thick, open thin), objects, signs and markings, people in
// their shirt colours with their velocity, groups, the robot with its heading,
// the goal, the expert's trajectory and the LiDAR points. The view is centred on
// the robot with its heading pointing up.
#pragma once

#include "olivia/model/lidar_io.hpp"
#include "olivia/sim/camera.hpp"
#include "olivia/sim/scene.hpp"

namespace olivia::sim {

struct TopDownConfig {
  int size_px = 240;          // square image
  double metres_across = 16;  // the width of the view
  double ahead_fraction = 0.3;  // the robot sits this far below the centre (more view ahead)
};

RgbImage render_topdown(const Scene& scene, const Trajectory* expert = nullptr,
                        const model::PointCloud* lidar = nullptr, const TopDownConfig& config = {});

}  // namespace olivia::sim
