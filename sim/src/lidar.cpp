// The 3-D LiDAR ray cast (lidar.hpp). For each azimuth the horizontal ray meets
// the scene's primitives (sensor_geometry.hpp) at known distances; every beam
// then walks those hits in order of distance and returns the first whose
// vertical extent contains the beam's height there (or whose top the descending
// beam lands on), unless the floor comes first.
#include "olivia/sim/lidar.hpp"

#include <algorithm>
#include <cmath>

#include "olivia/sim/rng.hpp"
#include "sensor_geometry.hpp"

namespace olivia::sim {

void LidarConfig::validate() const {
  std::string bad;
  if (beams < 1 || beams > 256) bad += " beams (1..256)";
  if (!(elevation_min_deg >= -89 && elevation_max_deg <= 89 && elevation_min_deg <= elevation_max_deg))
    bad += " elevation_min_deg/elevation_max_deg (-89..89, min <= max)";
  if (!(azimuth_resolution_deg >= 0.05 && azimuth_resolution_deg <= 45)) bad += " azimuth_resolution_deg (0.05..45)";
  if (!(azimuth_fov_deg > 0 && azimuth_fov_deg <= 360)) bad += " azimuth_fov_deg (0..360]";
  if (!(min_range >= 0 && max_range > min_range && max_range <= 300)) bad += " min_range/max_range";
  if (!(mount_height > 0 && mount_height < 3)) bad += " mount_height (0..3 m)";
  if (!(range_noise_sigma >= 0 && range_noise_sigma < 1)) bad += " range_noise_sigma (0..1 m)";
  if (!(dropout >= 0 && dropout < 1)) bad += " dropout [0, 1)";
  if (!bad.empty()) throw SimError(ErrorKind::kInvalidArgument, "lidar config: bad" + bad);
}

std::uint64_t lidar_seed(const Scene& scene) {
  return mix64(scene.seed * 0x9e3779b97f4a7c15ull ^ static_cast<std::uint64_t>(std::llround(scene.time * 1000)));
}

model::PointCloud simulate_lidar(const Scene& scene, const LidarConfig& config, std::uint64_t seed) {
  config.validate();
  const auto prims = detail::build_prims(scene, false);
  const Pose2& rp = scene.robot.pose;
  const Vec2 fwd{std::cos(rp.phi), std::sin(rp.phi)};
  const Vec2 origin = Vec2{rp.x, rp.y} + fwd * config.mount_forward;
  const double h = config.mount_height;
  const double deg = M_PI / 180.0;

  const int n_az = std::max(1, static_cast<int>(std::lround(config.azimuth_fov_deg / config.azimuth_resolution_deg)));
  const double az_step = config.azimuth_fov_deg / n_az * deg;
  const double az0 = config.azimuth_fov_deg >= 360 ? -M_PI : -0.5 * config.azimuth_fov_deg * deg;
  std::vector<double> tan_e(config.beams), cos_e(config.beams), sin_e(config.beams);
  for (int b = 0; b < config.beams; ++b) {
    const double e = config.beams == 1 ? 0.5 * (config.elevation_min_deg + config.elevation_max_deg) * deg
                                       : (config.elevation_min_deg + (config.elevation_max_deg - config.elevation_min_deg) * b / (config.beams - 1)) * deg;
    tan_e[b] = std::tan(e);
    cos_e[b] = std::cos(e);
    sin_e[b] = std::sin(e);
  }

  struct Candidate {
    double t_near, t_far, z0, z1;
    bool has_top;
  };
  std::vector<Candidate> hits;
  hits.reserve(32);
  Rng rng(seed);
  model::PointCloud out;
  out.reserve(static_cast<std::size_t>(n_az) * config.beams);
  const double horizontal_max = config.max_range;  // a beam's horizontal reach is below its range

  for (int i = 0; i < n_az; ++i) {
    const double a = az0 + (i + 0.5) * az_step;  // relative to the heading
    const Vec2 d{std::cos(rp.phi + a), std::sin(rp.phi + a)};
    hits.clear();
    for (const auto& p : prims) {
      detail::RayHit hit;
      if (!detail::intersect(p, origin, d, hit) || hit.t_near > horizontal_max) continue;
      const bool top = p.shape == detail::Shape::kBox || p.shape == detail::Shape::kCircle ||
                       p.shape == detail::Shape::kSphere;
      hits.push_back({hit.t_near, hit.t_far, p.z0, p.z1, top});
    }
    std::sort(hits.begin(), hits.end(), [](const Candidate& x, const Candidate& y) { return x.t_near < y.t_near; });
    for (int b = 0; b < config.beams; ++b) {
      const double te = tan_e[b];
      double t_hit = -1;
      const double t_floor = te < -1e-9 ? h / -te : 1e30;
      for (const auto& c : hits) {
        if (c.t_near >= t_floor) break;
        const double z = h + c.t_near * te;
        if (z >= c.z0 && z <= c.z1) {
          t_hit = c.t_near;
          break;
        }
        if (c.has_top && te < 0 && z > c.z1) {
          const double t_top = (h - c.z1) / -te;
          if (t_top <= c.t_far && t_top < t_floor) {
            t_hit = t_top;
            break;
          }
        }
      }
      if (t_hit < 0) {
        if (!config.floor_returns || t_floor > 1e29) continue;
        t_hit = t_floor;
      }
      double r = t_hit / cos_e[b];
      if (r > config.max_range || r < config.min_range) continue;
      // Draw noise and dropout for every return so the stream does not depend on the outcome.
      const double noise = rng.normal() * config.range_noise_sigma;
      const bool dropped = rng.uniform() < config.dropout;
      if (dropped) continue;
      r = std::max(config.min_range, r + noise);
      const double horiz = r * cos_e[b];
      out.push_back({static_cast<float>(config.mount_forward + horiz * std::cos(a)),
                     static_cast<float>(horiz * std::sin(a)), static_cast<float>(h + r * sin_e[b])});
    }
  }
  return out;
}

}  // namespace olivia::sim
