// Tests for sim/src/camera.cpp: geometry of the pinhole, people and doors where
// they should be, lighting, occlusion, encoding.
#include "olivia/sim/camera.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdlib>

#include "../../sim/src/sensor_geometry.hpp"  // skin tones
#include "test_support.hpp"

namespace olivia::sim {
namespace {

// A corridor along +x, 3 m wide, robot at the origin facing +x.
Scene corridor() {
  Scene s;
  s.scenario = "test";
  s.walls.push_back({{-2, 1.5}, {30, 1.5}, 2.5, {200, 200, 190}});
  s.walls.push_back({{-2, -1.5}, {30, -1.5}, 2.5, {200, 200, 190}});
  return s;
}

Person person_at(double x, double y, Color shirt) {
  Person p;
  p.id = 3;
  p.pos = {x, y};
  p.heading = M_PI;  // facing the robot
  p.shirt = shirt;
  p.trousers = {20, 20, 120};
  p.walking = false;
  return p;
}

CameraConfig clean() {
  CameraConfig c;
  c.noise_sigma = 0;
  return c;
}

// Columns whose pixel at row y is close to a colour.
std::vector<int> columns_with(const RgbImage& im, int y, Color c, int tol = 40) {
  std::vector<int> xs;
  for (int x = 0; x < im.width; ++x) {
    const Color p = im.at(x, y);
    if (std::abs(p.r - c.r) + std::abs(p.g - c.g) + std::abs(p.b - c.b) < tol) xs.push_back(x);
  }
  return xs;
}

// Count of pixels anywhere close to a colour.
int count_colour(const RgbImage& im, Color c, int tol = 45) {
  int n = 0;
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x) {
      const Color p = im.at(x, y);
      if (std::abs(p.r - c.r) + std::abs(p.g - c.g) + std::abs(p.b - c.b) < tol) ++n;
    }
  return n;
}

double mean_column(const std::vector<int>& xs) {
  double s = 0;
  for (int x : xs) s += x;
  return xs.empty() ? -1 : s / xs.size();
}

const Color kRed{220, 20, 20};

// With OLIVIA_TEST_DUMP=DIR set, tests write what they rendered there to look at.
void dump(const RgbImage& im, const std::string& name) {
  if (const char* dir = std::getenv("OLIVIA_TEST_DUMP")) test::write_file(std::string(dir) + "/" + name + ".png", encode_png(im));
}

TEST(Camera, PersonAheadIsInTheCentreColumns) {
  Scene s = corridor();
  s.people.push_back(person_at(3, 0, kRed));
  const auto cfg = clean();
  const auto im = render_camera(s, cfg);
  ASSERT_EQ(im.width, 160);
  ASSERT_EQ(im.height, 120);
  // The torso's height (about 1.1 m) projects above the horizon (camera at 0.5 m).
  const int row = static_cast<int>(60 - cfg.focal_px() * (1.15 - 0.5) / 3.0);
  const auto xs = columns_with(im, row, kRed, 60);
  ASSERT_GE(xs.size(), 3u);
  EXPECT_NEAR(mean_column(xs), 80, 4);
}

TEST(Camera, PersonOnTheLeftIsInTheLeftHalf) {
  Scene s = corridor();
  s.people.push_back(person_at(3, 1.0, kRed));
  const auto cfg = clean();
  const auto im = render_camera(s, cfg);
  const int row = static_cast<int>(60 - cfg.focal_px() * (1.15 - 0.5) / 3.0);
  const auto xs = columns_with(im, row, kRed, 60);
  ASSERT_GE(xs.size(), 3u);
  EXPECT_LT(mean_column(xs), 80);
  // Where the pinhole says it should be (the camera sits 0.1 m ahead of the robot centre).
  const auto u = project_column(s.robot.pose, {3, 1.0}, cfg);
  ASSERT_TRUE(u.has_value());
  EXPECT_NEAR(mean_column(xs), *u, 4);
  // And on the right when it is on the right.
  s.people[0].pos = {3, -1.0};
  const auto xr = columns_with(render_camera(s, cfg), row, kRed, 60);
  ASSERT_GE(xr.size(), 3u);
  EXPECT_GT(mean_column(xr), 80);
}

TEST(Camera, WallAtKnownDistanceFillsExpectedRows) {
  Scene s = corridor();
  s.walls.push_back({{4, -1.5}, {4, 1.5}, 2.5, {30, 200, 30}});  // an end wall 4 m ahead
  const auto cfg = clean();
  const auto im = render_camera(s, cfg);
  dump(im, "wall");
  const double f = cfg.focal_px();
  const double t = 4.0 - cfg.mount_forward;
  // The wall's foot (above the skirting) and its top lie at these rows.
  auto green_columns = [&](int y) {
    int n = 0;
    for (int x = 0; x < im.width; ++x) {
      const Color p = im.at(x, y);
      n += p.g > 2 * p.r && p.g > 100;
    }
    return n;
  };
  // The end wall spans the corridor: 3 m at 3.9 m depth is 2 * atan(1.5 / 3.9) = 42 degrees.
  const int expected = static_cast<int>(f * 3.0 / t);
  const int foot = static_cast<int>(60 + f * (0.5 - 0.15) / t);
  EXPECT_NEAR(green_columns(foot), expected, 6);
  const int top = static_cast<int>(std::floor(60 - f * (2.5 - 0.5) / t));
  EXPECT_EQ(green_columns(top - 2), 0);  // ceiling above the wall
  EXPECT_NEAR(green_columns(top + 2), expected, 6);
  EXPECT_EQ(green_columns(foot + 6), 0);  // floor below it
}

TEST(Camera, ClosedDoorDiffersFromOpen) {
  Scene s = corridor();
  s.walls.push_back({{5, -1.5}, {5, -0.5}, 2.5, {200, 200, 190}});
  s.walls.push_back({{5, 0.5}, {5, 1.5}, 2.5, {200, 200, 190}});
  Door d;
  d.a = {5, -0.5};
  d.b = {5, 0.5};
  d.color = {130, 60, 30};
  d.state = DoorState::kClosed;
  s.doors.push_back(d);
  const auto cfg = clean();
  const auto closed = render_camera(s, cfg);
  s.doors[0].state = DoorState::kOpen;
  const auto open = render_camera(s, cfg);
  dump(closed, "door_closed");
  dump(open, "door_open");
  // The closed door is a brown panel across the centre at eye height; open, the
  // corridor continues through it.
  const Color brown{120, 55, 28};
  const int centre_closed = static_cast<int>(columns_with(closed, 50, brown, 70).size());
  const int centre_open = static_cast<int>(columns_with(open, 50, brown, 70).size());
  EXPECT_GT(centre_closed, 10);
  EXPECT_LT(centre_open, centre_closed / 2);
  int differing = 0;
  for (std::size_t i = 0; i < closed.rgb.size(); ++i) differing += closed.rgb[i] != open.rgb[i];
  EXPECT_GT(differing, 1000);
}

TEST(Camera, LightingChangesBrightness) {
  Scene s = corridor();
  s.people.push_back(person_at(3, 0, kRed));
  s.light = 0.6;
  const double dim = render_camera(s, clean()).mean_brightness();
  s.light = 1.3;
  const double bright = render_camera(s, clean()).mean_brightness();
  EXPECT_GT(bright, dim * 1.5);
}

TEST(Camera, NearerThingsOccludeFartherOnes) {
  Scene s = corridor();
  s.people.push_back(person_at(6, 0, kRed));
  const auto cfg = clean();
  const int row = static_cast<int>(60 - cfg.focal_px() * (1.15 - 0.5) / 6.0);
  EXPECT_GE(columns_with(render_camera(s, cfg), row, kRed, 60).size(), 2u);
  // A tall blue box at 2 m hides the person (whichever order they come in).
  Object box;
  box.kind = "cart";
  box.center = {2, 0};
  box.half_extent = {0.3, 0.5};
  box.height = 1.9;
  box.color = {20, 40, 220};
  s.objects.push_back(box);
  const auto hidden = render_camera(s, cfg);
  EXPECT_EQ(columns_with(hidden, row, kRed, 60).size(), 0u);
  EXPECT_GT(columns_with(hidden, row, {20, 40, 220}, 80).size(), 10u);
  // A wall between hides people too, and in_camera_view agrees.
  EXPECT_TRUE(in_camera_view(s, {6, 0}));
  s.walls.push_back({{1, -1.5}, {1, 1.5}, 2.5, {200, 200, 190}});
  EXPECT_FALSE(in_camera_view(s, {6, 0}));
  EXPECT_FALSE(in_camera_view(s, {-3, 0}));  // behind
}

TEST(Camera, FacingDirectionShowsFaceOrHair) {
  Scene s = corridor();
  Person p = person_at(1.6, 0, kRed);
  s.people.push_back(p);
  const auto cfg = clean();
  const auto front = render_camera(s, cfg);
  s.people[0].heading = 0;  // back to the robot
  const auto back = render_camera(s, cfg);
  const Color skin = detail::skin_tone(3);
  EXPECT_GT(count_colour(front, skin, 40), count_colour(back, skin, 40) + 10);
}

TEST(Camera, MobilityAidsAndMarkingsAreVisible) {
  Scene s = corridor();
  Person p = person_at(3, 0, kRed);
  p.aid = MobilityAid::kWalker;
  s.people.push_back(p);
  const auto cfg = clean();
  const auto plain_cfg = cfg;
  Scene s_plain = s;
  s_plain.people[0].aid = MobilityAid::kNone;
  const auto with_aid = render_camera(s, cfg);
  dump(with_aid, "walker");
  auto differing = [](const RgbImage& a, const RgbImage& b) {
    int n = 0;
    for (std::size_t i = 0; i < a.rgb.size(); i += 3)
      n += std::abs(a.rgb[i] - b.rgb[i]) + std::abs(a.rgb[i + 1] - b.rgb[i + 1]) > 40;
    return n;
  };
  EXPECT_GT(differing(with_aid, render_camera(s_plain, plain_cfg)), 40);
  for (auto aid : {MobilityAid::kWheelchair, MobilityAid::kCane}) {
    Scene s_aid = s;
    s_aid.people[0].aid = aid;
    const auto im = render_camera(s_aid, cfg);
    dump(im, aid == MobilityAid::kCane ? "cane" : "wheelchair");
    EXPECT_GT(differing(im, render_camera(s_plain, plain_cfg)), 15);
  }
  // A yellow wet-floor sign.
  Marking m;
  m.kind = "wet_floor";
  m.position = {2.5, -0.8};
  s.markings.push_back(m);
  EXPECT_GT(count_colour(render_camera(s, cfg), {250, 205, 20}, 60), 40);
}

TEST(Camera, Deterministic) {
  // Speed is measured in bench/, not asserted here.
  Scene s = corridor();
  for (int i = 0; i < 8; ++i) s.people.push_back(person_at(2 + i, (i % 3) - 1.0, {50, 80, 160}));
  CameraConfig cfg;
  const auto a = render_camera(s, cfg);
  dump(a, "crowd");
  const auto b = render_camera(s, cfg);
  EXPECT_EQ(a.rgb, b.rgb);
}

TEST(Camera, EncodesPngAndJpeg) {
  Scene s = corridor();
  s.people.push_back(person_at(3, 0, kRed));
  const auto im = render_camera(s, clean());
  const auto png = encode_png(im);
  EXPECT_EQ(png.substr(1, 3), "PNG");
  EXPECT_EQ(decode_image(png).rgb, im.rgb);
  const auto jpg = decode_image(encode_jpeg(im, 95));
  EXPECT_EQ(jpg.width, im.width);
  EXPECT_NEAR(jpg.mean_brightness(), im.mean_brightness(), 3.0);
  EXPECT_THROW(decode_image("not an image"), SimError);
  CameraConfig bad;
  bad.width = 2;
  EXPECT_THROW(render_camera(s, bad), SimError);
}

}  // namespace
}  // namespace olivia::sim
