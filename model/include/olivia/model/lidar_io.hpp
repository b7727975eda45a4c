// LiDAR point clouds in and out: the formats the daemon, the synthetic world and
// training accept (ARCHITECTURE.md "Conventions"): PCD (ASCII, binary and
// binary_compressed, decoded by PCL's PCDReader from memory), raw little-endian
// float32 xyz triples, and JSON arrays [[x, y, z], ...]. Points are metres in the
// robot frame (x forward, y left, z up).
//
// PCL stays behind this header (it is slow to compile); only lidar_io.cpp includes it.
// Every decoder validates: at most `max_points` points, every coordinate finite.
// Failures throw olivia::model::ModelError naming the field (kInvalidArgument for a
// caller's bytes, kTooLarge for too many points, kIo for a file that cannot be read).
#pragma once

#include <array>
#include <cstddef>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json_fwd.hpp>

namespace olivia::model {

using Point3f = std::array<float, 3>;  // x, y, z in metres
using PointCloud = std::vector<Point3f>;

enum class LidarFormat {
  kAuto,    // sniff: a PCD header, a JSON array, else float32 triples
  kPcd,     // "application/x-pcd"
  kXyzF32,  // "application/octet-stream": little-endian float32 x, y, z repeated
  kJson,    // "application/json": [[x, y, z], ...] or {"points": [[x, y, z], ...]}
};

enum class PcdEncoding { kAscii, kBinary, kBinaryCompressed };

struct LidarDecodeOptions {
  std::size_t max_points = 262144;  // more points than this: ModelError(kTooLarge)
  bool drop_nonfinite = false;      // true: silently drop NaN/Inf points (organised
                                    // clouds from real sensors); false: reject them
  std::string field = "lidar";      // named in error messages ("lidar.points[3][1]")
};

// Decoders. Each validates the result (see check_points).
PointCloud decode_pcd(std::string_view bytes, const LidarDecodeOptions& options = {});
PointCloud decode_xyz_f32(std::string_view bytes, const LidarDecodeOptions& options = {});
PointCloud decode_json_points(const nlohmann::json& points, const LidarDecodeOptions& options = {});
PointCloud decode_lidar(std::string_view bytes, LidarFormat format = LidarFormat::kAuto,
                        const LidarDecodeOptions& options = {});
// Maps a Content-Type ("application/x-pcd", "application/octet-stream",
// "application/json"; parameters after ';' ignored) to a format; unknown: kAuto.
LidarFormat lidar_format_from_content_type(std::string_view content_type);

// Rejects too many points and non-finite coordinates (or drops the latter when
// options.drop_nonfinite). Returns the number of points dropped.
std::size_t check_points(PointCloud& cloud, const LidarDecodeOptions& options = {});

// Encoders. PCD: the header comes from PCL's PCDWriter (FIELDS x y z, SIZE 4,
// TYPE F, COUNT 1, WIDTH n, HEIGHT 1, VIEWPOINT identity).
std::string encode_pcd(const PointCloud& cloud, PcdEncoding encoding = PcdEncoding::kBinary);
std::string encode_xyz_f32(const PointCloud& cloud);

// Files. write_pcd writes through PCL's PCDWriter (to a temporary name, then renamed).
void write_pcd(const std::filesystem::path& path, const PointCloud& cloud,
               PcdEncoding encoding = PcdEncoding::kBinary);
PointCloud read_pcd(const std::filesystem::path& path, const LidarDecodeOptions& options = {});
// Any format by extension: .pcd, .json, else float32 triples (.bin, .xyz).
PointCloud read_lidar_file(const std::filesystem::path& path,
                           const LidarDecodeOptions& options = {});

}  // namespace olivia::model
