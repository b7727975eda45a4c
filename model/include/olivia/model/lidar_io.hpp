// LiDAR point clouds in and out: the formats the daemon, the synthetic world and
// training accept (ARCHITECTURE.md "Conventions"): PCD (ASCII, binary and
// binary_compressed, decoded by PCL's PCDReader from memory), raw little-endian
// float32 xyz triples, float32 x, y, z, intensity quadruples (KITTI's velodyne .bin),
// JSON arrays [[x, y, z], ...], and ROS sensor_msgs/PointCloud2 messages (the layout as
// JSON, the data bytes beside it). Points are metres in the robot frame (x forward,
// y left, z up). A PCD's VIEWPOINT (tx ty tz qw qx qy qz) is the pose of the cloud's
// frame in the robot frame: each point p is returned as R(q) p + t (DECISIONS.md).
//
// PCL stays behind this header (it is slow to compile); only lidar_pcd.cpp includes it.
// Every decoder validates: at most `max_points` points, every coordinate finite.
// Failures throw olivia::model::ModelError naming the field (kInvalidArgument for a
// caller's bytes, kTooLarge for too many points, kIo for a file that cannot be read).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json_fwd.hpp>

namespace olivia::model {

using Point3f = std::array<float, 3>;  // x, y, z in metres
using PointCloud = std::vector<Point3f>;

enum class LidarFormat {
  kAuto,     // sniff: a PCD header (looks_like_pcd), a JSON array, else float32 triples
  kPcd,      // "application/x-pcd"
  kXyzF32,   // "application/octet-stream": little-endian float32 x, y, z repeated
  kXyziF32,  // "application/x-xyzi-f32": little-endian float32 x, y, z, intensity
             // repeated (16 bytes a point, KITTI's .bin); the intensity is not used
  kJson,     // "application/json": [[x, y, z], ...] or {"points": [[x, y, z], ...]}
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
PointCloud decode_xyzi_f32(std::string_view bytes, const LidarDecodeOptions& options = {});
PointCloud decode_json_points(const nlohmann::json& points, const LidarDecodeOptions& options = {});
PointCloud decode_lidar(std::string_view bytes, LidarFormat format = LidarFormat::kAuto,
                        const LidarDecodeOptions& options = {});
// Maps a Content-Type ("application/x-pcd", "application/octet-stream",
// "application/x-xyzi-f32", "application/json"; parameters after ';' ignored) to a
// format; unknown: kAuto.
LidarFormat lidar_format_from_content_type(std::string_view content_type);
// Whether the bytes start as a PCD file: after blank space, "# .PCD", or comment lines
// ('#') and then a line starting with VERSION or FIELDS. What kAuto goes by, and what
// the daemon checks before it trusts a part's media type (curl sends a .pcd as
// application/octet-stream).
bool looks_like_pcd(std::string_view bytes);

// ROS sensor_msgs/PointCloud2: the message's layout, as a ROS bridge sends it in JSON
// ({"height", "width", "fields": [{"name", "offset", "datatype", "count"}],
// "is_bigendian", "point_step", "row_step", "is_dense", "data"}; "header" and "data"
// are not read here: the data bytes are passed to decode_pointcloud2 decoded).
struct PointCloud2Field {
  std::string name;
  std::uint32_t offset = 0;
  std::uint8_t datatype = 0;  // 1 INT8 .. 8 FLOAT64, as sensor_msgs/PointField
  std::uint32_t count = 1;
};
struct PointCloud2Layout {
  std::uint32_t height = 1, width = 0;
  std::vector<PointCloud2Field> fields;
  bool is_bigendian = false;
  std::uint32_t point_step = 0, row_step = 0;
  bool is_dense = false;
};
// Reads and checks the layout members of a message (an object; errors name
// "<field>.point_step", "<field>.fields[1].offset", ...). height, width, fields and
// point_step are required; row_step defaults to point_step x width, is_bigendian and
// is_dense to false. Every field must lie within point_step, row_step must be at least
// point_step x width, and x, y and z must be FLOAT32 (7) or FLOAT64 (8).
PointCloud2Layout pointcloud2_layout_from_json(const nlohmann::json& message,
                                               const LidarDecodeOptions& options = {});
// x, y and z of each point, read in place from `data` (point (r, c) at r x row_step +
// c x point_step, either byte order). The data must hold every row the layout declares
// (at least row_step x (height - 1) + point_step x width bytes); longer is accepted.
// Not is_dense: points with a NaN or infinite coordinate are skipped (how drivers mark
// no return); is_dense: such a point is an error. At most max_points points are kept.
PointCloud decode_pointcloud2(const PointCloud2Layout& layout, std::string_view data,
                              const LidarDecodeOptions& options = {});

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
