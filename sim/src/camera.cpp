// The first-person RGB camera (camera.hpp).
//
// Rendering: the image is drawn at `supersample` times its size. Each pixel row
// below the horizon sees the floor at depth f h / (row - cy), each row above it
// the ceiling; those fill the colour and depth buffers first. Then, column by
// column, a ray in the floor plane is intersected with every primitive
// (sensor_geometry.hpp); a hit paints the rows between its bottom and top edges
// at its depth, and boxes lower than the camera also paint their top face. A
// per-pixel depth test makes occlusion exact whatever the order. The result is
// downsampled with cv::INTER_AREA, scaled by Scene::light and given seeded noise.
#include "olivia/sim/camera.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "olivia/sim/rng.hpp"
#include "sensor_geometry.hpp"

namespace olivia::sim {
namespace {

using detail::Material;
using detail::Prim;
using detail::RayHit;
using detail::Shape;

struct Rgb {
  float r, g, b;
};
Rgb rgb(const Color& c, double k = 1.0) {
  return {static_cast<float>(c.r * k), static_cast<float>(c.g * k), static_cast<float>(c.b * k)};
}
Rgb mix(const Rgb& a, const Rgb& b, double t) {
  const float u = static_cast<float>(t), v = 1.0f - u;
  return {a.r * v + b.r * u, a.g * v + b.g * u, a.b * v + b.b * u};
}
double frac(double x) { return x - std::floor(x); }

struct View {
  int w = 0, h = 0;  // render size (supersampled)
  double f = 0, cx = 0, cy = 0, cam_h = 0, ceiling = 2.5, fade = 18;
  Vec2 origin{0, 0}, fwd{1, 0}, left{0, 1};
};

// The camera colour of a primitive's surface at height z.
Rgb surface_colour(const Prim& p, const RayHit& hit, double z, const Vec2& ray) {
  const double lambert = 0.62 + 0.38 * std::abs(hit.normal.dot(ray.normalized()));
  Rgb base = rgb(p.color);
  switch (p.mat) {
    case Material::kPlain: break;
    case Material::kWall:
      if (z < 0.1) base = rgb(p.color, 0.55);
      else if (frac(hit.s / 1.8) < 0.012 || frac(hit.s / 1.8) > 0.988) base = rgb(p.color, 0.82);
      else if (std::abs(z - 0.95) < 0.02) base = rgb(p.color, 0.9);
      break;
    case Material::kDoor: {
      const double w = (p.b - p.a).norm();
      if (hit.s > w - 0.17 && hit.s < w - 0.06 && z > 0.95 && z < 1.03) base = rgb(p.color2);
      else if (hit.s < 0.07 || hit.s > w - 0.04 || z > 2.0 || (z > 1.05 && z < 1.09)) base = rgb(p.color, 0.75);
      break;
    }
    case Material::kHead: {
      const double front = hit.normal.dot(p.facing);
      const double zc = 0.5 * (p.z0 + p.z1), r = 0.5 * (p.z1 - p.z0);
      const Vec2 side{-p.facing.y(), p.facing.x()};
      const double lat = std::abs(hit.normal.dot(side));
      if (z > zc + 0.55 * r || front < -0.1) {
        base = rgb(p.color2);
      } else {
        base = rgb(p.skin);
        if (front > 0.55 && z > zc && z < zc + 0.3 * r && lat > 0.15 && lat < 0.55) base = {40, 30, 30};
        else if (front > 0.6 && z < zc - 0.45 * r && lat < 0.35) base = rgb(p.skin, 0.7);  // mouth
      }
      break;
    }
    case Material::kTorso:
      if (hit.face == 0) {
        const double ht = p.z1 - p.z0;
        if (z > p.z1 - 0.1 * ht && std::abs(hit.s) < 0.35) base = rgb(p.skin);  // collar opening
        else if (std::abs(hit.s) < 0.06) base = rgb(p.color, 1.3);           // zip
      }
      break;
    case Material::kWetSign: {
      const double t = (z - p.z0) / (p.z1 - p.z0);
      if ((t > 0.45 && t < 0.6) || (t > 0.72 && t < 0.78 && std::abs(hit.s) < 0.4)) base = rgb(p.color2);
      break;
    }
    case Material::kSignPanel: {
      const double t = (z - p.z0) / (p.z1 - p.z0);
      if ((hit.face <= 1) && std::abs(hit.s) < 0.55 && t > 0.3 && t < 0.7 &&
          (std::abs(t - 0.5) < 0.06 || (hit.s > 0.2 && std::abs(t - 0.5) < 0.5 * (0.55 - hit.s))))
        base = rgb(p.color2);
      break;
    }
    case Material::kFoliage: {
      const double n = std::sin(hit.normal.x() * 23 + z * 31) * std::sin(hit.normal.y() * 19 - z * 17);
      base = rgb(p.color, 0.85 + 0.25 * n);
      break;
    }
    case Material::kWheel:
      if (hit.face >= 2 && std::abs(hit.s) < 0.18 && std::abs(z - 0.31) < 0.06) base = rgb(p.color2);
      break;
  }
  const float k = static_cast<float>(lambert * p.light_scale);
  return {base.r * k, base.g * k, base.b * k};
}

// A painted floor marking's colour at a floor point, if the point is on it.
bool marking_colour(const Marking& m, const Vec2& q, Rgb& out) {
  const double size = m.size > 0.05 ? m.size : 0.6;
  const Vec2 d = q - m.position;
  if (d.squaredNorm() > 9 * size * size + 4) return false;
  const double c = std::cos(m.yaw), s = std::sin(m.yaw);
  double u = c * d.x() + s * d.y(), v = -s * d.x() + c * d.y();
  const Rgb paint = rgb(m.color);
  auto arrow = [&](double uu, double vv) {
    if (uu >= -size && uu <= 0.3 * size && std::abs(vv) < 0.09 * size) return true;
    if (uu > 0.3 * size && uu < size) return std::abs(vv) < 0.4 * size * (size - uu) / (0.7 * size);
    return false;
  };
  if (m.kind == "wet_floor") {
    const double r2 = (u * u + v * v) / (size * size);  // the wet area, size in radius
    if (r2 < 1.0) {
      out = mix(out, Rgb{150, 170, 190}, 0.35 * (1 - r2));
      return true;
    }
    return false;
  }
  if (!m.on_floor) return false;
  if (m.kind == "keep_right") {
    // An arrow bending right of the marking's direction, beside a lane line on its left.
    if (std::abs(v - 0.55 * size) < 0.05 && std::abs(u) < 2.0 * size) {
      out = paint;
      return true;
    }
    const double a = -0.6;  // rotate the arrow 34 degrees to the right
    const double ur = std::cos(a) * u + std::sin(a) * v, vr = -std::sin(a) * u + std::cos(a) * v;
    if (arrow(ur, vr)) {
      out = paint;
      return true;
    }
    return false;
  }
  if (m.kind == "arrow") {
    if (arrow(u, v)) out = paint;
    return arrow(u, v);
  }
  if (m.kind == "slow_zone") {
    if (std::abs(u) < 0.25 * size && std::abs(v) < 2.0 * size) {
      out = (static_cast<int>(std::floor(v / 0.2)) % 2 == 0) ? paint : Rgb{235, 235, 235};
      return true;
    }
    return false;
  }
  if (m.kind == "queue_here") {
    const bool inside = std::abs(u) < 1.2 * size && std::abs(v) < 0.45 * size;
    const bool border = inside && (std::abs(u) > 1.2 * size - 0.06 || std::abs(v) > 0.45 * size - 0.06);
    const bool feet = std::abs(u) < 0.12 && std::abs(std::abs(v) - 0.12) < 0.05;
    if (border || feet) {
      out = paint;
      return true;
    }
    return false;
  }
  if (d.norm() < 0.5 * size) {
    out = paint;
    return true;
  }
  return false;
}

void fill_floor_and_ceiling(const Scene& scene, const View& vw, std::vector<Rgb>& col, std::vector<float>& depth) {
  const Rgb floor = rgb(scene.floor);
  const Rgb ceiling{226, 226, 220};
  for (int y = 0; y < vw.h; ++y) {
    const double dy = y + 0.5 - vw.cy;
    const bool below = dy > 0;
    if (std::abs(dy) < 1e-6) continue;
    const double t = below ? vw.f * vw.cam_h / dy : vw.f * (vw.ceiling - vw.cam_h) / -dy;
    for (int x = 0; x < vw.w; ++x) {
      const double lat = -(x + 0.5 - vw.cx) / vw.f;
      const Vec2 q = vw.origin + (vw.fwd + vw.left * lat) * t;
      Rgb c;
      if (below) {
        c = floor;
        const double tile = 0.6;
        const double gu = frac(q.x() / tile), gv = frac(q.y() / tile);
        const double grout = 0.02 + 0.004 * t;
        if (t < 9 && (gu < grout || gv < grout)) c = rgb(scene.floor, 0.88);
        if (((static_cast<int>(std::floor(q.x() / tile)) + static_cast<int>(std::floor(q.y() / tile))) & 1) != 0)
          c = {c.r * 0.97f, c.g * 0.97f, c.b * 0.97f};
        for (const auto& m : scene.markings) marking_colour(m, q, c);
      } else {
        c = ceiling;
        const bool panel = frac(q.x() / 3.0) < 0.2 && frac(q.y() / 2.4) < 0.25;
        if (panel) c = {255, 255, 250};
      }
      const double fade = 0.3 + 0.7 * std::exp(-t / vw.fade);
      const std::size_t i = static_cast<std::size_t>(y) * vw.w + x;
      col[i] = {static_cast<float>(c.r * fade), static_cast<float>(c.g * fade), static_cast<float>(c.b * fade)};
      depth[i] = static_cast<float>(t);
    }
  }
}

void paint_column(const View& vw, int x, const Prim& p, const RayHit& hit, const Vec2& ray,
                  std::vector<Rgb>& col, std::vector<float>& depth) {
  auto put = [&](int y, double t, const Rgb& c) {
    const std::size_t i = static_cast<std::size_t>(y) * vw.w + x;
    if (t >= depth[i]) return;
    const double fade = 0.3 + 0.7 * std::exp(-t / vw.fade);
    col[i] = {static_cast<float>(c.r * fade), static_cast<float>(c.g * fade), static_cast<float>(c.b * fade)};
    depth[i] = static_cast<float>(t);
  };
  double z0 = p.z0, z1 = p.z1;
  if (p.shape == Shape::kSphere) {
    const double zc = 0.5 * (p.z0 + p.z1);
    z0 = zc - hit.half_chord;
    z1 = zc + hit.half_chord;
  }
  const double t = hit.t_near;
  // Front face: rows whose height at depth t lies in [z0, z1].
  const double row_top = vw.cy + vw.f * (vw.cam_h - z1) / t;
  const double row_bot = vw.cy + vw.f * (vw.cam_h - z0) / t;
  const int y0 = std::max(0, static_cast<int>(std::ceil(row_top - 0.5)));
  const int y1 = std::min(vw.h - 1, static_cast<int>(std::floor(row_bot - 0.5)));
  for (int y = y0; y <= y1; ++y) {
    const double z = vw.cam_h - (y + 0.5 - vw.cy) * t / vw.f;
    put(y, t, surface_colour(p, hit, z, ray));
  }
  // Top face of a box or cylinder below the camera: from its far edge to its near edge.
  if ((p.shape == Shape::kBox || p.shape == Shape::kCircle) && z1 < vw.cam_h - 1e-3) {
    const double top_far = vw.cy + vw.f * (vw.cam_h - z1) / hit.t_far;
    const int ya = std::max(0, static_cast<int>(std::ceil(top_far - 0.5)));
    const int yb = std::min(vw.h - 1, static_cast<int>(std::floor(row_top - 0.5)));
    Rgb top = rgb(p.color, 1.08 * p.light_scale);
    if (p.mat == Material::kWheel) top = rgb(p.color);
    for (int y = ya; y <= yb; ++y) {
      const double tt = vw.f * (vw.cam_h - z1) / (y + 0.5 - vw.cy);
      put(y, tt, top);
    }
  }
}

}  // namespace

void CameraConfig::validate() const {
  std::string bad;
  if (width < 8 || width > 4096) bad += " width (8..4096)";
  if (height < 8 || height > 4096) bad += " height (8..4096)";
  if (!(hfov_deg >= 10 && hfov_deg <= 170)) bad += " hfov_deg (10..170)";
  if (!(mount_height > 0.05 && mount_height < 2.4)) bad += " mount_height (0.05..2.4 m)";
  if (supersample < 1 || supersample > 4) bad += " supersample (1..4)";
  if (!(noise_sigma >= 0 && noise_sigma <= 50)) bad += " noise_sigma (0..50)";
  if (!(fade_distance > 0)) bad += " fade_distance (> 0)";
  if (!bad.empty()) throw SimError(ErrorKind::kInvalidArgument, "camera config: bad" + bad);
}

double CameraConfig::focal_px() const { return 0.5 * width / std::tan(0.5 * hfov_deg * M_PI / 180.0); }

double RgbImage::mean_brightness() const {
  if (rgb.empty()) return 0;
  double s = 0;
  for (auto v : rgb) s += v;
  return s / static_cast<double>(rgb.size());
}

Pose2 camera_pose(const Pose2& robot, const CameraConfig& config) {
  return {robot.x + config.mount_forward * std::cos(robot.phi),
          robot.y + config.mount_forward * std::sin(robot.phi), robot.phi};
}

std::optional<double> project_column(const Pose2& robot, const Vec2& world_point, const CameraConfig& config) {
  const Pose2 cam = camera_pose(robot, config);
  const Vec2 p = world_to_robot(cam, world_point);
  if (p.x() <= 1e-6) return std::nullopt;
  const double u = 0.5 * config.width - config.focal_px() * p.y() / p.x();
  if (u < 0 || u > config.width) return std::nullopt;
  return u;
}

bool in_camera_view(const Scene& scene, const Vec2& point, const CameraConfig& config, double range) {
  if (!project_column(scene.robot.pose, point, config)) return false;
  const Pose2 cam = camera_pose(scene.robot.pose, config);
  const Vec2 o{cam.x, cam.y};
  const Vec2 d = point - o;
  if (d.norm() > range) return false;
  auto blocks = [&](const Vec2& a, const Vec2& b) {
    detail::Prim seg;
    seg.shape = Shape::kSegment;
    seg.a = a;
    seg.b = b;
    RayHit hit;
    return detail::intersect(seg, o, d, hit) && hit.t_near < 1.0 - 1e-6;
  };
  for (const auto& w : scene.walls)
    if (blocks(w.a, w.b)) return false;
  for (const auto& door : scene.doors)
    if (door.state == DoorState::kClosed && blocks(door.a, door.b)) return false;
  return true;
}

RgbImage render_camera(const Scene& scene, const CameraConfig& config) {
  config.validate();
  View vw;
  const int ss = config.supersample;
  vw.w = config.width * ss;
  vw.h = config.height * ss;
  vw.f = config.focal_px() * ss;
  vw.cx = 0.5 * vw.w;
  vw.cy = 0.5 * vw.h;
  vw.cam_h = config.mount_height;
  vw.ceiling = detail::ceiling_height(scene);
  vw.fade = config.fade_distance;
  const Pose2 cam = camera_pose(scene.robot.pose, config);
  vw.origin = {cam.x, cam.y};
  vw.fwd = {std::cos(cam.phi), std::sin(cam.phi)};
  vw.left = {-vw.fwd.y(), vw.fwd.x()};

  const std::size_t n = static_cast<std::size_t>(vw.w) * vw.h;
  std::vector<Rgb> col(n, Rgb{0, 0, 0});
  std::vector<float> depth(n, 1e9f);
  fill_floor_and_ceiling(scene, vw, col, depth);

  const std::vector<Prim> prims = detail::build_prims(scene, true);
  for (int x = 0; x < vw.w; ++x) {
    const double lat = -(x + 0.5 - vw.cx) / vw.f;
    const Vec2 ray = vw.fwd + vw.left * lat;  // forward component 1: t is depth
    for (const auto& p : prims) {
      RayHit hit;
      if (detail::intersect(p, vw.origin, ray, hit)) paint_column(vw, x, p, hit, ray, col, depth);
    }
  }

  // To 8 bits with the scene's lighting, downsample, add noise.
  const double light = std::clamp(scene.light, 0.2, 2.0);
  cv::Mat big(vw.h, vw.w, CV_8UC3);
  for (int y = 0; y < vw.h; ++y) {
    auto* row = big.ptr<std::uint8_t>(y);
    for (int x = 0; x < vw.w; ++x) {
      const Rgb& c = col[static_cast<std::size_t>(y) * vw.w + x];
      row[3 * x + 0] = cv::saturate_cast<std::uint8_t>(c.r * light);
      row[3 * x + 1] = cv::saturate_cast<std::uint8_t>(c.g * light);
      row[3 * x + 2] = cv::saturate_cast<std::uint8_t>(c.b * light);
    }
  }
  cv::Mat small;
  if (ss > 1) cv::resize(big, small, cv::Size(config.width, config.height), 0, 0, cv::INTER_AREA);
  else small = big;
  if (config.noise_sigma > 0) {
    cv::Mat noise(small.size(), CV_16SC3);
    const std::uint64_t seed = mix64(scene.seed ^ mix64(static_cast<std::uint64_t>(std::llround(scene.time * 1000)) + 17));
    cv::RNG rng(seed);
    rng.fill(noise, cv::RNG::NORMAL, 0, config.noise_sigma);
    cv::Mat s16;
    small.convertTo(s16, CV_16SC3);
    s16 += noise;
    s16.convertTo(small, CV_8UC3);
  }
  RgbImage out;
  out.width = config.width;
  out.height = config.height;
  out.rgb.assign(small.data, small.data + static_cast<std::size_t>(3) * config.width * config.height);
  return out;
}

std::string encode_png(const RgbImage& image) {
  cv::Mat rgb(image.height, image.width, CV_8UC3, const_cast<std::uint8_t*>(image.rgb.data()));
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  std::vector<std::uint8_t> buf;
  if (!cv::imencode(".png", bgr, buf)) throw SimError(ErrorKind::kInternal, "camera: PNG encoding failed");
  return {buf.begin(), buf.end()};
}

std::string encode_jpeg(const RgbImage& image, int quality) {
  cv::Mat rgb(image.height, image.width, CV_8UC3, const_cast<std::uint8_t*>(image.rgb.data()));
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  std::vector<std::uint8_t> buf;
  if (!cv::imencode(".jpg", bgr, buf, {cv::IMWRITE_JPEG_QUALITY, std::clamp(quality, 1, 100)}))
    throw SimError(ErrorKind::kInternal, "camera: JPEG encoding failed");
  return {buf.begin(), buf.end()};
}

RgbImage decode_image(std::string_view bytes) {
  std::vector<std::uint8_t> buf(bytes.begin(), bytes.end());
  cv::Mat bgr = cv::imdecode(buf, cv::IMREAD_COLOR);
  if (bgr.empty()) throw SimError(ErrorKind::kInvalidArgument, "image: not a decodable PNG or JPEG");
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  RgbImage out;
  out.width = rgb.cols;
  out.height = rgb.rows;
  out.rgb.assign(rgb.data, rgb.data + rgb.total() * 3);
  return out;
}

RgbImage hconcat(const std::vector<RgbImage>& images) {
  RgbImage out;
  for (const auto& im : images) {
    out.width += im.width;
    out.height = std::max(out.height, im.height);
  }
  out.rgb.assign(static_cast<std::size_t>(3) * out.width * out.height, 0);
  int x0 = 0;
  for (const auto& im : images) {
    for (int y = 0; y < im.height; ++y)
      std::copy_n(im.rgb.data() + static_cast<std::size_t>(3) * y * im.width, 3 * im.width,
                  out.rgb.data() + 3 * (static_cast<std::size_t>(y) * out.width + x0));
    x0 += im.width;
  }
  return out;
}

}  // namespace olivia::sim
