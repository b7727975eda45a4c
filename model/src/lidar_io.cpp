// LiDAR I/O (lidar_io.hpp): float32 x, y, z (and intensity) arrays, JSON points and ROS
// PointCloud2, the format dispatch and the checks every decoder applies. PCD is in
// lidar_pcd.cpp, the only file of olivia_model that includes PCL.
//
// float32 x, y, z, intensity quadruples and ROS PointCloud2 data are read in
// place from the caller's bytes: the only copy is the returned cloud.
#include "olivia/model/lidar_io.hpp"

#include <bit>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>

#include "lidar_io_internal.hpp"

namespace olivia::model {
using lidar_detail::fail;
using lidar_detail::read_bytes;
using lidar_detail::to_f32;
namespace {

[[maybe_unused]] float load_f32_le(const char* p) {  // big-endian hosts only
  std::uint32_t u;
  std::memcpy(&u, p, 4);
  if constexpr (std::endian::native == std::endian::big) u = __builtin_bswap32(u);
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}

void store_f32_le(char* p, float f) {
  std::uint32_t u;
  std::memcpy(&u, &f, 4);
  if constexpr (std::endian::native == std::endian::big) u = __builtin_bswap32(u);
  std::memcpy(p, &u, 4);
}

}  // namespace

std::size_t check_points(PointCloud& cloud, const LidarDecodeOptions& options) {
  std::size_t dropped = 0;
  if (options.drop_nonfinite) {
    std::size_t w = 0;
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      const auto& p = cloud[i];
      if (std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2])) cloud[w++] = p;
    }
    dropped = cloud.size() - w;
    cloud.resize(w);
  } else {
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      for (int k = 0; k < 3; ++k) {
        if (!std::isfinite(cloud[i][k]))
          fail(ErrorKind::kInvalidArgument, options.field + ".points[" + std::to_string(i) + "][" +
                                                std::to_string(k) + "] is not a finite number");
      }
    }
  }
  if (cloud.size() > options.max_points)
    fail(ErrorKind::kTooLarge, options.field + ": " + std::to_string(cloud.size()) +
                                   " points, more than the limit of " +
                                   std::to_string(options.max_points));
  return dropped;
}

// A raw layout of n points: refused past the limit unless non-finite points may still be
// dropped (check_points then applies the limit to what is left).
static void check_raw_point_count(std::size_t n, const LidarDecodeOptions& options) {
  if (n > options.max_points && !options.drop_nonfinite)
    fail(ErrorKind::kTooLarge, options.field + ": " + std::to_string(n) +
                                   " points, more than the limit of " +
                                   std::to_string(options.max_points));
}

PointCloud decode_xyz_f32(std::string_view bytes, const LidarDecodeOptions& options) {
  if (bytes.size() % 12 != 0)
    fail(ErrorKind::kInvalidArgument, options.field + ": expected float32 xyz triples, got " +
                                          std::to_string(bytes.size()) + " bytes");
  const std::size_t n = bytes.size() / 12;
  check_raw_point_count(n, options);
  PointCloud out(n);
  static_assert(sizeof(Point3f) == 12, "PointCloud is packed float32 xyz triples");
  if constexpr (std::endian::native == std::endian::little) {
    if (n > 0) std::memcpy(out.data(), bytes.data(), 12 * n);  // the one copy, as one block
  } else {
    for (std::size_t i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k) out[i][k] = load_f32_le(bytes.data() + 12 * i + 4 * k);
  }
  check_points(out, options);
  return out;
}

PointCloud decode_xyzi_f32(std::string_view bytes, const LidarDecodeOptions& options) {
  if (bytes.size() % 16 != 0)
    fail(ErrorKind::kInvalidArgument, options.field + ": expected float32 x, y, z, intensity quadruples (16 bytes a "
                                                      "point), got " + std::to_string(bytes.size()) + " bytes");
  const std::size_t n = bytes.size() / 16;
  check_raw_point_count(n, options);
  // The intensity (the fourth float) is skipped: nothing downstream uses it.
  PointCloud out(n);
  for (std::size_t i = 0; i < n; ++i) {
    const char* p = bytes.data() + 16 * i;
    if constexpr (std::endian::native == std::endian::little)
      std::memcpy(out[i].data(), p, 12);
    else
      for (int k = 0; k < 3; ++k) out[i][k] = load_f32_le(p + 4 * k);
  }
  check_points(out, options);
  return out;
}

PointCloud decode_json_points(const nlohmann::json& j, const LidarDecodeOptions& options) {
  const nlohmann::json* arr = &j;
  std::string base = options.field;
  if (j.is_object()) {
    if (!j.contains("points"))
      fail(ErrorKind::kInvalidArgument, options.field + ": expected an array of [x, y, z] or {\"points\": [...]}");
    arr = &j.at("points");
    base += ".points";
  }
  if (!arr->is_array()) fail(ErrorKind::kInvalidArgument, base + ": expected an array of [x, y, z]");
  if (arr->size() > options.max_points && !options.drop_nonfinite)
    fail(ErrorKind::kTooLarge, options.field + ": " + std::to_string(arr->size()) +
                                   " points, more than the limit of " +
                                   std::to_string(options.max_points));
  PointCloud out;
  out.reserve(arr->size());
  for (std::size_t i = 0; i < arr->size(); ++i) {
    const auto& p = (*arr)[i];
    if (!p.is_array() || p.size() != 3)
      fail(ErrorKind::kInvalidArgument, base + "[" + std::to_string(i) + "]: expected [x, y, z]");
    Point3f q;
    for (int k = 0; k < 3; ++k) {
      if (!p[k].is_number())
        fail(ErrorKind::kInvalidArgument,
             base + "[" + std::to_string(i) + "][" + std::to_string(k) + "] is not a number");
      q[k] = static_cast<float>(p[k].get<double>());
    }
    out.push_back(q);
  }
  LidarDecodeOptions o = options;
  if (j.is_object()) o.field = options.field;  // check_points appends ".points[i]"
  check_points(out, o);
  return out;
}

namespace {
// sensor_msgs/PointField's datatypes, 1 to 8: their names and sizes.
constexpr const char* kPc2TypeNames[9] = {"?",     "INT8",   "UINT8",   "INT16",  "UINT16",
                                          "INT32", "UINT32", "FLOAT32", "FLOAT64"};
constexpr std::uint32_t kPc2TypeSizes[9] = {0, 1, 1, 2, 2, 4, 4, 4, 8};
constexpr std::uint8_t kPc2Float32 = 7, kPc2Float64 = 8;

// A member of the message that must be an unsigned 32-bit integer (ROS's uint32).
std::uint32_t pc2_uint(const nlohmann::json& obj, const char* key, const std::string& name, bool required,
                       std::uint32_t fallback = 0) {
  const auto it = obj.find(key);
  if (it == obj.end() || it->is_null()) {
    if (required) fail(ErrorKind::kInvalidArgument, name + ": missing (an unsigned integer)");
    return fallback;
  }
  if (!it->is_number_integer())
    fail(ErrorKind::kInvalidArgument, name + ": expected an unsigned integer, got " + std::string(it->type_name()));
  // A JSON text's non-negative integers parse as unsigned; a value built in C++ may be signed.
  if (it->is_number_unsigned() ? it->get<std::uint64_t>() <= 0xffffffffu
                               : it->get<std::int64_t>() >= 0 && it->get<std::int64_t>() <= 0xffffffff)
    return static_cast<std::uint32_t>(it->get<std::uint64_t>());
  fail(ErrorKind::kInvalidArgument, name + ": " + it->dump() + " is outside [0, 4294967295]");
}

bool pc2_bool(const nlohmann::json& obj, const char* key, const std::string& name) {
  const auto it = obj.find(key);
  if (it == obj.end() || it->is_null()) return false;
  if (!it->is_boolean())
    fail(ErrorKind::kInvalidArgument, name + ": expected true or false, got " + std::string(it->type_name()));
  return it->get<bool>();
}

template <typename T>
T load_swapped(const char* p, bool swap) {
  static_assert(sizeof(T) == 4 || sizeof(T) == 8);
  if constexpr (sizeof(T) == 4) {
    std::uint32_t u;
    std::memcpy(&u, p, 4);
    if (swap) u = __builtin_bswap32(u);
    return std::bit_cast<T>(u);
  } else {
    std::uint64_t u;
    std::memcpy(&u, p, 8);
    if (swap) u = __builtin_bswap64(u);
    return std::bit_cast<T>(u);
  }
}
}  // namespace

PointCloud2Layout pointcloud2_layout_from_json(const nlohmann::json& m, const LidarDecodeOptions& options) {
  const std::string& f = options.field;
  if (!m.is_object())
    fail(ErrorKind::kInvalidArgument,
         f + ": expected a sensor_msgs/PointCloud2 object, got " + std::string(m.type_name()));
  PointCloud2Layout l;
  l.height = pc2_uint(m, "height", f + ".height", true);
  l.width = pc2_uint(m, "width", f + ".width", true);
  l.point_step = pc2_uint(m, "point_step", f + ".point_step", true);
  l.is_bigendian = pc2_bool(m, "is_bigendian", f + ".is_bigendian");
  l.is_dense = pc2_bool(m, "is_dense", f + ".is_dense");
  const auto fields = m.find("fields");
  if (fields == m.end() || !fields->is_array())
    fail(ErrorKind::kInvalidArgument, f + ".fields: expected an array of {name, offset, datatype, count}");
  if (fields->size() > 1024) fail(ErrorKind::kInvalidArgument, f + ".fields: more than 1024 fields");
  for (std::size_t i = 0; i < fields->size(); ++i) {
    const std::string at = f + ".fields[" + std::to_string(i) + "]";
    const auto& j = (*fields)[i];
    if (!j.is_object()) fail(ErrorKind::kInvalidArgument, at + ": expected an object {name, offset, datatype, count}");
    PointCloud2Field pf;
    const auto name = j.find("name");
    if (name == j.end() || !name->is_string() || name->get_ref<const std::string&>().size() > 256)
      fail(ErrorKind::kInvalidArgument, at + ".name: expected a string (at most 256 bytes)");
    pf.name = name->get<std::string>();
    pf.offset = pc2_uint(j, "offset", at + ".offset", true);
    const std::uint32_t type = pc2_uint(j, "datatype", at + ".datatype", true);
    if (type < 1 || type > 8)
      fail(ErrorKind::kInvalidArgument, at + ".datatype: " + std::to_string(type) +
                                            " is not a sensor_msgs/PointField datatype (1 INT8 .. 8 FLOAT64)");
    pf.datatype = static_cast<std::uint8_t>(type);
    pf.count = pc2_uint(j, "count", at + ".count", false, 1);
    const std::uint64_t end = std::uint64_t{pf.offset} + std::uint64_t{kPc2TypeSizes[type]} * pf.count;
    if (end > l.point_step)
      fail(ErrorKind::kInvalidArgument, at + ": '" + pf.name + "' ends at byte " + std::to_string(end) +
                                            ", past point_step " + std::to_string(l.point_step));
    const bool axis = pf.name == "x" || pf.name == "y" || pf.name == "z";
    if (axis) {
      for (const auto& other : l.fields)
        if (other.name == pf.name) fail(ErrorKind::kInvalidArgument, at + ".name: '" + pf.name + "' appears twice");
      if (pf.datatype != kPc2Float32 && pf.datatype != kPc2Float64)
        fail(ErrorKind::kInvalidArgument, at + ".datatype: '" + pf.name + "' must be FLOAT32 (7) or FLOAT64 (8), got " +
                                              std::to_string(type) + " (" + kPc2TypeNames[type] + ")");
      if (pf.count < 1)
        fail(ErrorKind::kInvalidArgument, at + ".count: '" + pf.name + "' must have a count of at least 1");
    }
    l.fields.push_back(std::move(pf));
  }
  for (const char* axis : {"x", "y", "z"}) {
    bool found = false;
    for (const auto& pf : l.fields) found |= pf.name == axis;
    if (!found) fail(ErrorKind::kInvalidArgument, f + ".fields: no '" + axis + "' field (x, y and z are needed)");
  }
  const std::uint64_t row = std::uint64_t{l.point_step} * l.width;
  const auto default_row_step = static_cast<std::uint32_t>(std::min<std::uint64_t>(row, 0xffffffffu));
  l.row_step = pc2_uint(m, "row_step", f + ".row_step", false, default_row_step);
  if (l.row_step < row)
    fail(ErrorKind::kInvalidArgument, f + ".row_step: " + std::to_string(l.row_step) +
                                          " is less than point_step x width (" + std::to_string(row) + ")");
  return l;
}

PointCloud decode_pointcloud2(const PointCloud2Layout& l, std::string_view data, const LidarDecodeOptions& options) {
  const std::string& f = options.field;
  // The layout is checked again here: a caller may have built it by hand.
  const PointCloud2Field* axis[3] = {nullptr, nullptr, nullptr};
  const char* names[3] = {"x", "y", "z"};
  for (const auto& pf : l.fields) {
    for (int k = 0; k < 3; ++k)
      if (pf.name == names[k] && !axis[k]) axis[k] = &pf;
  }
  for (int k = 0; k < 3; ++k) {
    if (!axis[k]) fail(ErrorKind::kInvalidArgument, f + ".fields: no '" + names[k] + "' field (x, y and z are needed)");
    const auto* a = axis[k];
    if (a->datatype != kPc2Float32 && a->datatype != kPc2Float64)
      fail(ErrorKind::kInvalidArgument, f + ".fields: '" + names[k] + "' must be FLOAT32 (7) or FLOAT64 (8)");
    if (std::uint64_t{a->offset} + kPc2TypeSizes[a->datatype] > l.point_step)
      fail(ErrorKind::kInvalidArgument, f + ".fields: '" + names[k] + "' lies outside point_step");
  }
  const std::uint64_t n = std::uint64_t{l.width} * l.height;
  const std::uint64_t row = std::uint64_t{l.point_step} * l.width;
  if (l.row_step < row)
    fail(ErrorKind::kInvalidArgument, f + ".row_step: " + std::to_string(l.row_step) +
                                          " is less than point_step x width (" + std::to_string(row) + ")");
  // Every declared point must be in the data: the last row ends at
  // row_step x (height - 1) + point_step x width (and so point_step x width x height fits).
  const std::uint64_t need = n == 0 ? 0 : std::uint64_t{l.row_step} * (l.height - 1) + row;
  if (data.size() < need)
    fail(ErrorKind::kInvalidArgument, f + ".data: " + std::to_string(data.size()) + " bytes, the layout needs " +
                                          std::to_string(need) + " (height " + std::to_string(l.height) + ", width " +
                                          std::to_string(l.width) + ", point_step " + std::to_string(l.point_step) +
                                          ", row_step " + std::to_string(l.row_step) + ")");
  const bool skip = !l.is_dense || options.drop_nonfinite;
  // As the other formats: an organised cloud may shrink below the limit once its
  // invalid points are skipped, but no more than 4x the limit is ever allocated.
  if ((n > options.max_points && !skip) || n > 4 * std::uint64_t{options.max_points})
    fail(ErrorKind::kTooLarge, f + ": " + std::to_string(n) + " points, more than the limit of " +
                                   std::to_string(options.max_points));
  const bool swap = l.is_bigendian != (std::endian::native == std::endian::big);
  std::size_t off[3];
  bool f64[3];
  for (int k = 0; k < 3; ++k) {
    off[k] = axis[k]->offset;
    f64[k] = axis[k]->datatype == kPc2Float64;
  }
  PointCloud out;
  out.reserve(static_cast<std::size_t>(n));
  for (std::uint32_t r = 0; r < l.height; ++r) {
    const char* rowp = data.data() + std::uint64_t{l.row_step} * r;
    for (std::uint32_t c = 0; c < l.width; ++c) {
      const char* p = rowp + std::uint64_t{l.point_step} * c;
      Point3f q;
      for (int k = 0; k < 3; ++k)
        q[k] = f64[k] ? to_f32(load_swapped<double>(p + off[k], swap)) : load_swapped<float>(p + off[k], swap);
      if (!std::isfinite(q[0]) || !std::isfinite(q[1]) || !std::isfinite(q[2])) {
        if (skip) continue;
        fail(ErrorKind::kInvalidArgument, f + ".data: point " + std::to_string(std::uint64_t{r} * l.width + c) +
                                              " (row " + std::to_string(r) +
                                              ", column " + std::to_string(c) +
                                              ") has a NaN or infinite coordinate, and is_dense is true");
      }
      out.push_back(q);
    }
  }
  check_points(out, options);  // the limit, after skipping
  return out;
}

LidarFormat lidar_format_from_content_type(std::string_view ct) {
  const auto semi = ct.find(';');
  if (semi != std::string_view::npos) ct = ct.substr(0, semi);
  while (!ct.empty() && ct.back() == ' ') ct.remove_suffix(1);
  if (ct == "application/x-pcd" || ct == "application/pcd" || ct == "text/x-pcd") return LidarFormat::kPcd;
  if (ct == "application/octet-stream" || ct == "application/x-xyz-f32") return LidarFormat::kXyzF32;
  if (ct == "application/x-xyzi-f32") return LidarFormat::kXyziF32;
  if (ct == "application/json") return LidarFormat::kJson;
  return LidarFormat::kAuto;
}

namespace {
bool is_blank(char c) { return c == ' ' || c == '\n' || c == '\r' || c == '\t'; }
}  // namespace

bool looks_like_pcd(std::string_view bytes) {
  std::size_t i = 0;
  while (i < bytes.size() && is_blank(bytes[i])) ++i;
  if (bytes.substr(i).starts_with("# .PCD")) return true;
  // Comment lines, then the first header line. Bounded: a header is short, and raw floats
  // that happen to start with '#' are not searched through for a newline.
  for (int lines = 0; lines < 64 && i < bytes.size() && i < 4096; ++lines) {
    const std::string_view rest = bytes.substr(i);
    if (rest.starts_with("VERSION") || rest.starts_with("FIELDS")) return true;
    if (rest[0] != '#') return false;
    const std::size_t nl = rest.substr(0, 4096 - i).find('\n');
    if (nl == std::string_view::npos) return false;
    i += nl + 1;
    while (i < bytes.size() && is_blank(bytes[i])) ++i;
  }
  return false;
}

PointCloud decode_lidar(std::string_view bytes, LidarFormat format, const LidarDecodeOptions& options) {
  if (format == LidarFormat::kAuto) {
    std::size_t i = 0;
    while (i < bytes.size() && is_blank(bytes[i])) ++i;
    const std::string_view rest = bytes.substr(i);
    if (looks_like_pcd(bytes))
      format = LidarFormat::kPcd;
    else if (rest.starts_with("[") || rest.starts_with("{"))
      format = LidarFormat::kJson;
    else
      format = LidarFormat::kXyzF32;
  }
  switch (format) {
    case LidarFormat::kPcd: return decode_pcd(bytes, options);
    case LidarFormat::kXyzF32: return decode_xyz_f32(bytes, options);
    case LidarFormat::kXyziF32: return decode_xyzi_f32(bytes, options);
    case LidarFormat::kJson: {
      nlohmann::json j = nlohmann::json::parse(bytes, nullptr, /*allow_exceptions=*/false);
      if (j.is_discarded()) fail(ErrorKind::kInvalidArgument, options.field + ": not valid JSON");
      return decode_json_points(j, options);
    }
    case LidarFormat::kAuto: break;
  }
  fail(ErrorKind::kInternal, "lidar: unreachable format");
}

std::string encode_xyz_f32(const PointCloud& cloud) {
  std::string out(12 * cloud.size(), '\0');
  for (std::size_t i = 0; i < cloud.size(); ++i)
    for (int k = 0; k < 3; ++k) store_f32_le(out.data() + 12 * i + 4 * k, cloud[i][k]);
  return out;
}

PointCloud read_lidar_file(const std::filesystem::path& path, const LidarDecodeOptions& options) {
  const std::string ext = path.extension().string();
  const std::string bytes = read_bytes(path);
  if (ext == ".pcd") return decode_pcd(bytes, options);
  if (ext == ".json") return decode_lidar(bytes, LidarFormat::kJson, options);
  return decode_xyz_f32(bytes, options);
}

}  // namespace olivia::model
