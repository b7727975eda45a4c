#include "olivia/sim/metrics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace olivia::sim {

double trajectory_mse(const Trajectory& predicted, const Trajectory& reference) {
  double sum = 0;
  for (std::size_t i = 1; i < predicted.size(); ++i) {
    const double dx = predicted[i].x - reference[i].x, dy = predicted[i].y - reference[i].y;
    sum += dx * dx + dy * dy;
  }
  return sum / static_cast<double>(predicted.size() - 1);
}

double hausdorff(const std::vector<Vec2>& a, const std::vector<Vec2>& b) {
  if (a.empty() || b.empty()) return 0;
  const auto directed = [](const std::vector<Vec2>& p, const std::vector<Vec2>& q) {
    double worst = 0;
    for (const auto& x : p) {
      double best = std::numeric_limits<double>::infinity();
      for (const auto& y : q) best = std::min(best, (x - y).squaredNorm());
      worst = std::max(worst, best);
    }
    return std::sqrt(worst);
  };
  return std::max(directed(a, b), directed(b, a));
}

double trajectory_hausdorff(const Trajectory& a, const Trajectory& b) {
  std::vector<Vec2> pa, pb;
  for (const auto& p : a) pa.emplace_back(p.x, p.y);
  for (const auto& p : b) pb.emplace_back(p.x, p.y);
  return hausdorff(pa, pb);
}

double path_length(const std::vector<Vec2>& points) {
  double len = 0;
  for (std::size_t i = 1; i < points.size(); ++i) len += (points[i] - points[i - 1]).norm();
  return len;
}

double rms_jerk(const std::vector<Vec2>& points, double dt) {
  if (points.size() < 4 || !(dt > 0)) return 0;
  double sum = 0;
  const double inv = 1.0 / (dt * dt * dt);
  for (std::size_t i = 3; i < points.size(); ++i) {
    const Vec2 j = (points[i] - 3.0 * points[i - 1] + 3.0 * points[i - 2] - points[i - 3]) * inv;
    sum += j.squaredNorm();
  }
  return std::sqrt(sum / static_cast<double>(points.size() - 3));
}

DisplacementError displacement_error(const std::vector<Vec2>& path,
                                     const std::vector<Vec2>& reference) {
  if (path.size() != reference.size())
    throw SimError(ErrorKind::kInvalidArgument, "displacement_error: the paths differ in length");
  DisplacementError e;
  if (path.empty()) return e;
  for (std::size_t k = 0; k < path.size(); ++k) e.ade += (path[k] - reference[k]).norm();
  e.ade /= static_cast<double>(path.size());
  e.fde = (path.back() - reference.back()).norm();
  return e;
}

DisplacementError reference_error(const TimedPath& path, const TimedPath& reference) {
  std::vector<Vec2> at, ref;
  for (std::size_t k = 1; k < reference.time.size(); ++k) {
    at.push_back(path_position(path, reference.time[k]));
    ref.push_back(reference.pos[k]);
  }
  return displacement_error(at, ref);
}

std::vector<Vec2> straight_line_positions(const Vec2& from, const Vec2& to, double speed,
                                          const std::vector<double>& times) {
  std::vector<Vec2> out;
  const double dist = (to - from).norm();
  for (double t : times) {
    const double s = times.empty() ? 0.0 : std::max(0.0, speed * (t - times.front()));
    out.push_back(dist < 1e-12 || s >= dist ? to : Vec2(from + (s / dist) * (to - from)));
  }
  return out;
}

DisplacementError straight_line_error(const TimedPath& reference, double speed) {
  if (reference.empty()) return {};
  TimedPath line;
  line.time = reference.time;
  line.pos =
      straight_line_positions(reference.pos.front(), reference.pos.back(), speed, reference.time);
  return reference_error(line, reference);
}

MeanStd mean_std(const std::vector<double>& values) {
  MeanStd out;
  if (values.empty()) return out;
  for (double v : values) out.mean += v;
  out.mean /= static_cast<double>(values.size());
  double var = 0;
  for (double v : values) var += (v - out.mean) * (v - out.mean);
  out.stddev = std::sqrt(var / static_cast<double>(values.size()));
  return out;
}

}  // namespace olivia::sim
