// Fuzzes the LiDAR decoders of olivia_model (lidar_io.hpp): decode_pcd, decode_xyz_f32
// and decode_lidar with every format. olivia::Error (a ModelError naming the field) is
// the expected rejection of bad bytes; any other exception escapes and libFuzzer
// reports it, as it does a crash or a sanitizer finding.
//
// Input: byte 0 picks the options (drop_nonfinite, a small or the default point
// limit), the rest is the payload.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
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
  for (auto f : {LidarFormat::kAuto, LidarFormat::kPcd, LidarFormat::kXyzF32, LidarFormat::kJson}) {
    expect_decode_or_error([&] { return olivia::model::decode_lidar(bytes, f, o); }, o);
  }
  return 0;
}
