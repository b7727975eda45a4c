// Fuzzes the LiDAR decoders of olivia_model (lidar_io.hpp): decode_pcd, decode_xyz_f32,
// decode_xyzi_f32, decode_lidar with every format (kAuto: looks_like_pcd), and the ROS
// PointCloud2 reader (pointcloud2_layout_from_json + decode_pointcloud2). olivia::Error
// (a ModelError naming the field) is the expected rejection of bad bytes; any other
// exception escapes and libFuzzer reports it, as it does a crash or a sanitizer finding.
//
// Input: byte 0 picks the options (drop_nonfinite, a small or the default point
// limit), the rest is the payload. For PointCloud2 the payload is the message's layout
// as one line of JSON, a newline, then its data bytes (the corpus' *.pc2 seeds).
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <string_view>

#include "olivia/model/error.hpp"
#include "olivia/model/lidar_io.hpp"

namespace {

using olivia::model::LidarDecodeOptions;
using olivia::model::LidarFormat;
using olivia::model::PointCloud;

// What every decoder promises of a cloud it returns.
void check_cloud(const PointCloud& cloud, const LidarDecodeOptions& o) {
  if (cloud.size() > o.max_points) std::abort();
  for (const auto& p : cloud) {
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) std::abort();
  }
}

template <typename F>
void expect_decode_or_error(F&& decode, const LidarDecodeOptions& o) {
  try {
    check_cloud(decode(), o);
  } catch (const olivia::Error&) {
    // Rejected with a message naming the field: the expected outcome for bad bytes.
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const std::uint8_t flags = data[0];
  const std::string_view bytes(reinterpret_cast<const char*>(data + 1), size - 1);
  LidarDecodeOptions o;
  o.drop_nonfinite = (flags & 1) != 0;
  if (flags & 2) o.max_points = 64;

  expect_decode_or_error([&] { return olivia::model::decode_pcd(bytes, o); }, o);
  expect_decode_or_error([&] { return olivia::model::decode_xyz_f32(bytes, o); }, o);
  expect_decode_or_error([&] { return olivia::model::decode_xyzi_f32(bytes, o); }, o);
  for (auto f : {LidarFormat::kAuto, LidarFormat::kPcd, LidarFormat::kXyzF32, LidarFormat::kXyziF32,
                 LidarFormat::kJson}) {
    expect_decode_or_error([&] { return olivia::model::decode_lidar(bytes, f, o); }, o);
  }

  // PointCloud2: a layout line (a short one: the daemon bounds a request's JSON before
  // parsing, see json_parse.hpp) and the data after it.
  const std::size_t nl = bytes.find('\n');
  if (nl != std::string_view::npos && nl <= 8192) {
    const auto layout = nlohmann::json::parse(bytes.substr(0, nl), nullptr, /*allow_exceptions=*/false);
    if (!layout.is_discarded()) {
      expect_decode_or_error(
          [&] {
            const auto l = olivia::model::pointcloud2_layout_from_json(layout, o);
            return olivia::model::decode_pointcloud2(l, bytes.substr(nl + 1), o);
          },
          o);
    }
  }
  return 0;
}
