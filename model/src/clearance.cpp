// The clearance loss (clearance.hpp).
#include "olivia/model/clearance.hpp"

#include <cmath>
#include <cstdint>
#include <limits>
#include <unordered_set>

#include "olivia/model/error.hpp"

namespace olivia::model {

ObstaclePoints obstacle_points(const PointCloud& cloud, const ClearanceConfig& c) {
  ObstaclePoints out;
  std::unordered_set<std::int64_t> seen;
  const auto cells = static_cast<std::int64_t>(std::ceil(2 * c.range / c.cell)) + 1;
  for (const Point3f& p : cloud) {
    if (!(p[2] > c.z_min && p[2] <= c.z_max)) continue;
    if (!(std::abs(p[0]) <= c.range && std::abs(p[1]) <= c.range)) continue;
    const auto ix = static_cast<std::int64_t>(std::floor((p[0] + c.range) / c.cell));
    const auto iy = static_cast<std::int64_t>(std::floor((p[1] + c.range) / c.cell));
    if (seen.insert(iy * cells + ix).second) out.push_back({p[0], p[1]});
  }
  return out;
}

ClearanceResult clearance_loss(const std::vector<Mat>& traj, const std::vector<const ObstaclePoints*>& obstacles,
                               const ClearanceConfig& c) {
  if (traj.empty()) throw ModelError(ErrorKind::kInvalidArgument, "clearance_loss: no trajectories");
  const int b = static_cast<int>(traj[0].rows()), cols = static_cast<int>(traj[0].cols()), p = cols / 3;
  if (static_cast<int>(obstacles.size()) != b)
    throw ModelError(ErrorKind::kInvalidArgument, "clearance_loss: one obstacle list per sample");
  for (const Mat& t : traj)
    if (t.rows() != b || t.cols() != cols)
      throw ModelError(ErrorKind::kInvalidArgument, "clearance_loss: trajectory shapes differ");
  ClearanceResult r;
  r.dtraj.assign(traj.size(), Mat::Zero(b, cols));
  if (p < 2 || b == 0) return r;
  const double scale = static_cast<double>(c.weight) / (static_cast<double>(p - 1) * b);
  const double rad = c.radius;
  for (int i = 0; i < b; ++i) {
    const ObstaclePoints* obs = obstacles[static_cast<std::size_t>(i)];
    if (!obs || obs->empty()) continue;
    for (std::size_t k = 0; k < traj.size(); ++k) {
      for (int t = 1; t < p; ++t) {
        const double x = traj[k](i, 3 * t), y = traj[k](i, 3 * t + 1);
        double best = std::numeric_limits<double>::infinity(), bx = 0, by = 0;
        for (const auto& o : *obs) {
          const double dx = x - o[0], dy = y - o[1];
          if (std::abs(dx) >= rad || std::abs(dy) >= rad) continue;
          const double d2 = dx * dx + dy * dy;
          if (d2 < best) best = d2, bx = dx, by = dy;
        }
        if (!(best < rad * rad)) continue;
        const double d = std::sqrt(best);
        const double pen = rad - d;
        r.loss += scale * pen * pen;
        ++r.violations;
        if (d > 1e-9) {
          // d/dx (rad - d)^2 = -2 (rad - d) dx / d
          r.dtraj[k](i, 3 * t) += static_cast<float>(-2.0 * scale * pen * bx / d);
          r.dtraj[k](i, 3 * t + 1) += static_cast<float>(-2.0 * scale * pen * by / d);
        }
      }
    }
  }
  return r;
}

}  // namespace olivia::model
