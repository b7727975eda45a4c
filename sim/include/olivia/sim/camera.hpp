// The robot's first-person RGB camera: a pinhole camera mounted on the robot,
// looking along its heading, rendered from a Scene by per-column ray casting with
// a depth buffer (OpenCV holds the buffers, anti-aliases and encodes; it stays
// behind this header).
//
// What it draws: a tiled floor with painted markings (keep_right arrows, slow
// zones, queue boxes), a ceiling with light panels, walls with skirting and panel
// joints, doors (closed: a panel with a handle; open or half open: the leaf swung
// aside and the gap seen through), objects as boxes with height (plants with a
// pot and foliage), standing signs (a yellow wet_floor A-frame), and people as
// figures: shoes, legs in trouser colour, a torso in shirt colour with a collar
// on its front, arms, a head with the face on the front and hair at the back (so
// the way a person faces shows), children at their smaller height, and mobility
// aids (a wheelchair with wheels and backrest, a walker frame, a white cane).
// Scene::light scales the brightness; far things fade; nearer things occlude.
//
// Image axes: column 0 is the left edge (the robot's left, +y), row 0 the top.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "olivia/sim/scene.hpp"

namespace olivia::sim {

struct CameraConfig {
  int width = 160;             // px
  int height = 120;            // px
  double hfov_deg = 90;        // horizontal field of view; square pixels
  double mount_height = 0.5;   // m above the floor
  double mount_forward = 0.1;  // m ahead of the robot's centre
  int supersample = 2;         // render at this multiple and downsample (anti-aliasing)
  double noise_sigma = 1.5;    // sensor noise, grey levels (seeded by scene seed and time)
  double fade_distance = 18;   // m: brightness falls to 1/e of its fading part here
  void validate() const;       // throws SimError(kInvalidArgument) naming the field
  double focal_px() const;     // focal length in pixels
};

// An 8-bit RGB image, row-major, 3 bytes a pixel (R, G, B).
struct RgbImage {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;
  Color at(int x, int y) const {
    const std::size_t i = 3 * (static_cast<std::size_t>(y) * width + x);
    return {rgb[i], rgb[i + 1], rgb[i + 2]};
  }
  double mean_brightness() const;  // mean of R, G and B over the image, 0..255
};

RgbImage render_camera(const Scene& scene, const CameraConfig& config = {});

// The camera's pose in the world (its position and heading) for a robot pose.
Pose2 camera_pose(const Pose2& robot, const CameraConfig& config = {});
// The image column (0 .. width, fractional) where a world point on the floor plane
// projects, or nothing when it is behind the camera or outside the field of view.
std::optional<double> project_column(const Pose2& robot, const Vec2& world_point,
                                     const CameraConfig& config = {});
// True when the point is inside the field of view, within `range` metres and not
// hidden behind a wall or closed door (people and objects do not count).
bool in_camera_view(const Scene& scene, const Vec2& world_point, const CameraConfig& config = {},
                    double range = 15.0);

// Encoding and decoding (OpenCV imencode / imdecode).
std::string encode_png(const RgbImage& image);
std::string encode_jpeg(const RgbImage& image, int quality = 90);
RgbImage decode_image(std::string_view bytes);  // PNG or JPEG; throws SimError(kInvalidArgument)
// Places images side by side (same height; shorter ones are padded with black).
RgbImage hconcat(const std::vector<RgbImage>& images);

}  // namespace olivia::sim
