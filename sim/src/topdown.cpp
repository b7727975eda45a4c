// The top-down view (topdown.hpp), drawn with OpenCV.
#include "olivia/sim/topdown.hpp"

#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace olivia::sim {
namespace {

cv::Scalar bgr(const Color& c) { return {double(c.r), double(c.g), double(c.b)}; }  // the Mat is RGB

}  // namespace

RgbImage render_topdown(const Scene& scene, const Trajectory* expert, const model::PointCloud* lidar,
                        const TopDownConfig& config) {
  const int n = config.size_px;
  cv::Mat im(n, n, CV_8UC3, bgr(scene.floor));
  const double ppm = n / config.metres_across;
  const Pose2& rp = scene.robot.pose;
  // Robot frame (x forward = up, y left = left) to pixels.
  auto px_robot = [&](double x, double y) {
    return cv::Point(static_cast<int>(std::lround(n / 2.0 - y * ppm)),
                     static_cast<int>(std::lround(n / 2.0 + config.ahead_fraction * n / 2.0 - x * ppm)));
  };
  auto px = [&](const Vec2& w) {
    const Vec2 r = world_to_robot(rp, w);
    return px_robot(r.x(), r.y());
  };
  const int lw = std::max(1, n / 160);
  for (const auto& m : scene.markings) {
    const int r = std::max(2, static_cast<int>(m.size * ppm * 0.5));
    cv::rectangle(im, px(m.position) - cv::Point(r, r), px(m.position) + cv::Point(r, r), bgr(m.color), cv::FILLED);
  }
  for (const auto& w : scene.walls) cv::line(im, px(w.a), px(w.b), cv::Scalar(60, 60, 60), 2 * lw, cv::LINE_AA);
  for (const auto& d : scene.doors) {
    const bool closed = d.state == DoorState::kClosed;
    cv::line(im, px(d.a), px(d.b), bgr(d.color), closed ? 3 * lw : lw, cv::LINE_AA);
  }
  for (const auto& o : scene.objects) {
    const Vec2 u{std::cos(o.yaw), std::sin(o.yaw)}, v{-u.y(), u.x()};
    std::vector<cv::Point> poly;
    for (const auto& [a, b] : std::vector<std::pair<double, double>>{{1, 1}, {1, -1}, {-1, -1}, {-1, 1}})
      poly.push_back(px(o.center + u * (a * o.half_extent.x()) + v * (b * o.half_extent.y())));
    cv::fillConvexPoly(im, poly, bgr(o.color), cv::LINE_AA);
  }
  for (const auto& g : scene.groups)
    cv::circle(im, px(g.center), static_cast<int>(g.radius * ppm), cv::Scalar(120, 120, 120), lw, cv::LINE_AA);
  if (lidar) {
    for (const auto& p : *lidar) {
      if (p[2] < 0.05) continue;  // floor returns would cover everything
      const cv::Point q = px_robot(p[0], p[1]);
      if (q.x >= 0 && q.y >= 0 && q.x < n && q.y < n) im.at<cv::Vec3b>(q) = cv::Vec3b(230, 20, 20);
    }
  }
  for (const auto& p : scene.people) {
    const cv::Point c = px(p.pos);
    const int r = std::max(2, static_cast<int>(p.radius * ppm));
    cv::circle(im, c, r, bgr(p.shirt), cv::FILLED, cv::LINE_AA);
    cv::circle(im, c, r, p.vulnerable() ? cv::Scalar(255, 0, 255) : cv::Scalar(20, 20, 20), lw, cv::LINE_AA);
    const Vec2 face = p.pos + Vec2{std::cos(p.heading), std::sin(p.heading)} * p.radius;
    cv::line(im, c, px(face), cv::Scalar(250, 250, 250), lw, cv::LINE_AA);
    if (p.vel.norm() > 0.1) cv::arrowedLine(im, c, px(p.pos + p.vel * 1.0), cv::Scalar(30, 30, 30), lw, cv::LINE_AA, 0, 0.3);
  }
  const cv::Point goal = px(scene.goal);
  cv::drawMarker(im, goal, cv::Scalar(0, 160, 0), cv::MARKER_STAR, 6 * lw, lw);
  if (expert) {
    for (std::size_t i = 1; i < expert->size(); ++i)
      cv::line(im, px_robot((*expert)[i - 1].x, (*expert)[i - 1].y), px_robot((*expert)[i].x, (*expert)[i].y),
               cv::Scalar(0, 180, 60), 2 * lw, cv::LINE_AA);
  }
  const cv::Point robot = px_robot(0, 0);
  cv::circle(im, robot, std::max(3, static_cast<int>(scene.robot.radius * ppm)), cv::Scalar(250, 200, 0), cv::FILLED, cv::LINE_AA);
  cv::line(im, robot, px_robot(0.5, 0), cv::Scalar(20, 20, 20), 2 * lw, cv::LINE_AA);
  RgbImage out;
  out.width = out.height = n;
  out.rgb.assign(im.data, im.data + im.total() * 3);
  return out;
}

}  // namespace olivia::sim
