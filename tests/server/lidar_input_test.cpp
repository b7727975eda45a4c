// LiDAR as robots send it, through the real HTTP path of POST /v1/plan: a ROS
// sensor_msgs/PointCloud2 message (JSON body and multipart part), KITTI-style x, y, z,
// intensity float32, and a PCD sent with curl's default media type. The answer's
// "lidar_points" says how many points the daemon read.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <functional>
#include <limits>

#include "daemon_helpers.hpp"
#include "server_fixture.hpp"

namespace olivia::server {
namespace {

using nlohmann::json;
using olivia::test::b64;

// One daemon for the suite (loopback, the lite model, a point limit of 1000).
class LidarInput : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    models_ = new olivia::test::TempDir();
    ServerConfig cfg;
    cfg.model_dir = olivia::test::write_lite_model(*models_ / "v0001").string();
    cfg.max_lidar_points = 1000;
    fixture_ = new olivia::test::ServerFixture(cfg);
  }
  static void TearDownTestSuite() {
    delete fixture_;
    delete models_;
    fixture_ = nullptr;
    models_ = nullptr;
  }

  // POSTs a JSON plan body; returns (status, parsed answer).
  static std::pair<int, json> post(const json& body) {
    auto r = fixture_->client().Post("/v1/plan", body.dump(), "application/json");
    if (!r) return {0, json()};
    return {r->status, json::parse(r->body, nullptr, false)};
  }
  static std::pair<int, json> post(const httplib::MultipartFormDataItems& items) {
    auto r = fixture_->client().Post("/v1/plan", items);
    if (!r) return {0, json()};
    return {r->status, json::parse(r->body, nullptr, false)};
  }
  static std::string message(const json& j) { return j.is_object() ? j["error"].value("message", "") : ""; }
  static json plan() {
    auto p = olivia::test::plan_body(3, false);
    p.erase("lidar");
    return p;
  }
  static httplib::MultipartFormDataItems form(httplib::MultipartFormData lidar) {
    return {{"image", olivia::test::synthetic_frame(4), "frame.png", "image/png"},
            std::move(lidar),
            {"goal", R"({"x": 3, "y": 0})", "", "application/json"},
            {"store", "false", "", ""}};
  }

  static olivia::test::TempDir* models_;
  static olivia::test::ServerFixture* fixture_;
};
olivia::test::TempDir* LidarInput::models_ = nullptr;
olivia::test::ServerFixture* LidarInput::fixture_ = nullptr;

// A PointCloud2 message as a ROS 2 bridge serialises it: organised (2 rows), x y z
// FLOAT32 then an intensity, little-endian, data in base64; `nan_at` points are NaN.
json pointcloud2(const std::vector<std::array<float, 3>>& pts, std::size_t nan_at = SIZE_MAX) {
  const std::uint32_t width = static_cast<std::uint32_t>(pts.size() / 2), step = 16;
  std::string data(pts.size() * step, '\0');
  for (std::size_t i = 0; i < pts.size(); ++i) {
    float v[4] = {pts[i][0], pts[i][1], pts[i][2], 0.5f};
    if (i == nan_at) v[0] = v[1] = v[2] = std::numeric_limits<float>::quiet_NaN();
    std::memcpy(data.data() + i * step, v, sizeof v);
  }
  return {{"header", {{"stamp", {{"sec", 1700000000}, {"nanosec", 0}}}, {"frame_id", "base_link"}}},
          {"height", 2},
          {"width", width},
          {"fields",
           {{{"name", "x"}, {"offset", 0}, {"datatype", 7}, {"count", 1}},
            {{"name", "y"}, {"offset", 4}, {"datatype", 7}, {"count", 1}},
            {{"name", "z"}, {"offset", 8}, {"datatype", 7}, {"count", 1}},
            {{"name", "intensity"}, {"offset", 12}, {"datatype", 7}, {"count", 1}}}},
          {"is_bigendian", false},
          {"point_step", step},
          {"row_step", step * width},
          {"data", b64(data)},
          {"is_dense", nan_at == SIZE_MAX}};
}

TEST_F(LidarInput, PointCloud2InTheJsonBody) {
  const auto pts = olivia::test::ring_points(40);
  auto p = plan();
  p["lidar"] = pointcloud2(pts);
  p["lidar"]["format"] = "pointcloud2";
  auto [status, j] = post(p);
  EXPECT_EQ(status, 200) << j.dump().substr(0, 300);
  EXPECT_EQ(j["lidar_points"], 40);
  // The message exactly as a bridge sends it (no "format"), not dense, one NaN point.
  p["lidar"] = pointcloud2(pts, 7);
  std::tie(status, j) = post(p);
  EXPECT_EQ(status, 200) << j.dump().substr(0, 300);
  EXPECT_EQ(j["lidar_points"], 39);
  // Dense yet holding a NaN: refused, naming the point.
  p["lidar"]["is_dense"] = true;
  std::tie(status, j) = post(p);
  EXPECT_EQ(status, 400);
  EXPECT_NE(message(j).find("lidar.data: point 7"), std::string::npos) << message(j);
}

TEST_F(LidarInput, PointCloud2ErrorsNameTheField) {
  const auto pts = olivia::test::ring_points(10);
  auto expect = [&](const std::function<void(json&)>& change, int want, const std::string& field) {
    auto p = plan();
    p["lidar"] = pointcloud2(pts);
    p["lidar"]["format"] = "pointcloud2";
    change(p["lidar"]);
    const auto [status, j] = post(p);
    EXPECT_EQ(status, want) << field << ": " << j.dump().substr(0, 300);
    EXPECT_EQ(message(j).rfind(field, 0), 0u) << "message '" << message(j) << "' should start with " << field;
  };
  expect([](json& m) { m["point_step"] = 8; }, 400, "lidar.fields[2]: 'z' ends at byte 12, past point_step 8");
  expect([](json& m) { m["row_step"] = 10; }, 400, "lidar.row_step: 10 is less than point_step x width (80)");
  expect([](json& m) { m["height"] = 3; }, 400, "lidar.data: 160 bytes, the layout needs 240");
  expect([](json& m) { m["fields"][0]["datatype"] = 4; }, 400, "lidar.fields[0].datatype: 'x' must be FLOAT32");
  expect([](json& m) { m.erase("height"); }, 400, "lidar.height: missing");
  expect([](json& m) { m["data"] = 12; }, 400, "lidar.data: expected a base64 string");
  expect([](json& m) { m["data"] = "not*base64"; }, 400, "lidar.data: not valid base64");
  expect([](json& m) { m["format"] = "pointcloud3"; }, 400, "lidar.format: 'pointcloud3' is not");
  // More points than --max-lidar-points (1000): 413.
  auto p = plan();
  p["lidar"] = pointcloud2(olivia::test::ring_points(1002));
  const auto [status, j] = post(p);
  EXPECT_EQ(status, 413) << j.dump().substr(0, 300);
  EXPECT_EQ(message(j).rfind("lidar: 1002 points", 0), 0u) << message(j);
}

TEST_F(LidarInput, PointCloud2AsAMultipartPart) {
  const auto pts = olivia::test::ring_points(30);
  auto items = form({"lidar", pointcloud2(pts).dump(), "scan.json", "application/json"});
  items.push_back({"lidar_format", "pointcloud2", "", ""});
  auto [status, j] = post(items);
  EXPECT_EQ(status, 200) << j.dump().substr(0, 300);
  EXPECT_EQ(j["lidar_points"], 30);
  // Without lidar_format, a JSON part that is a message is read as one.
  std::tie(status, j) = post(form({"lidar", pointcloud2(pts, 0).dump(), "scan.json", "application/json"}));
  EXPECT_EQ(status, 200) << j.dump().substr(0, 300);
  EXPECT_EQ(j["lidar_points"], 29);
  // lidar_format pointcloud2 and bytes that are not JSON.
  items = form({"lidar", olivia::test::xyz_bytes(pts), "scan.bin", "application/octet-stream"});
  items.push_back({"lidar_format", "pointcloud2", "", ""});
  std::tie(status, j) = post(items);
  EXPECT_EQ(status, 400);
  EXPECT_NE(message(j).find("lidar: not valid JSON (lidar_format pointcloud2"), std::string::npos) << message(j);
}

TEST_F(LidarInput, XyziF32IsNotReadAsTriples) {
  // 12 points of 16 bytes: 192 bytes, which xyz_f32 would take for 16 triples.
  std::string bytes;
  for (const auto& q : olivia::test::ring_points(12)) {
    const float v[4] = {q[0], q[1], q[2], 0.75f};
    bytes.append(reinterpret_cast<const char*>(v), sizeof v);
  }
  auto p = plan();
  p["lidar"] = {{"format", "xyzi_f32"}, {"data", b64(bytes)}};
  auto [status, j] = post(p);
  EXPECT_EQ(status, 200) << j.dump().substr(0, 300);
  EXPECT_EQ(j["lidar_points"], 12);
  std::tie(status, j) = post(form({"lidar", bytes, "000000.bin", "application/x-xyzi-f32"}));
  EXPECT_EQ(status, 200) << j.dump().substr(0, 300);
  EXPECT_EQ(j["lidar_points"], 12);
  auto items = form({"lidar", bytes, "000000.bin", "application/octet-stream"});
  items.push_back({"lidar_format", "xyzi_f32", "", ""});
  std::tie(status, j) = post(items);
  EXPECT_EQ(status, 200) << j.dump().substr(0, 300);
  EXPECT_EQ(j["lidar_points"], 12);
  p["lidar"]["data"] = b64(bytes + std::string(12, '\0'));
  std::tie(status, j) = post(p);
  EXPECT_EQ(status, 400);
  EXPECT_NE(message(j).find("16 bytes a point"), std::string::npos) << message(j);
}

// curl -F lidar=@scan.pcd sends application/octet-stream: the PCD header decides.
TEST_F(LidarInput, PcdIsRecognisedWhateverTheMediaType) {
  const std::string pcd = "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\n"
                          "TYPE F F F\nCOUNT 1 1 1\nWIDTH 5\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 5\n"
                          "DATA ascii\n1 0 0.2\n2 0 0.2\n3 1 0.2\n0 2 0.2\n-1 -1 0.2\n";
  ASSERT_NE(pcd.size() % 12, 0u) << "sized as the reported case: not a multiple of 12 bytes";
  ASSERT_NE(pcd.size() % 16, 0u);
  for (const char* type : {"application/octet-stream", "text/plain", "application/x-pcd"}) {
    const auto [status, j] = post(form({"lidar", pcd, "scan.pcd", type}));
    EXPECT_EQ(status, 200) << type << ": " << j.dump().substr(0, 300);
    EXPECT_EQ(j["lidar_points"], 5) << type;
  }
  // A named format still wins: these bytes are not float32 quadruples.
  auto items = form({"lidar", pcd, "scan.pcd", "application/octet-stream"});
  items.push_back({"lidar_format", "xyzi_f32", "", ""});
  const auto [status, j] = post(items);
  EXPECT_EQ(status, 400) << j.dump().substr(0, 300);
  // A VIEWPOINT that is no pose is refused, naming it.
  std::string bad = pcd;
  bad.replace(bad.find("VIEWPOINT 0 0 0 1"), 17, "VIEWPOINT 0 0 0 3");
  const auto [bad_status, bad_j] = post(form({"lidar", bad, "scan.pcd", "application/octet-stream"}));
  EXPECT_EQ(bad_status, 400);
  EXPECT_NE(message(bad_j).find("VIEWPOINT"), std::string::npos) << message(bad_j);
}

}  // namespace
}  // namespace olivia::server
