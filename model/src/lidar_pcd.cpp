// LiDAR I/O, the PCD format (lidar_io.hpp; the other formats are in lidar_io.cpp). The
// only file of olivia_model that includes PCL.
//
// PCD decoding is done in memory with PCL's PCDReader: readHeader() on a stream of
// the header alone (up to the end of the first DATA line), then readBodyASCII() on a
// stream of the body or readBodyBinary() on the byte buffer (binary_compressed); an
// uncompressed binary body is read in place, without PCL's copy of it (issue 15: up to
// ~260k points a scan). PCL trusts the header, so before PCL
// sees the bytes a small pre-scan here checks the point count against the limit
// (readHeader() allocates WIDTH x HEIGHT x point_step bytes) and that the binary
// body is really as long as the header says (readBodyBinary() gets no length).
// The x, y, z fields are then copied out by offset (FLOAT32 or FLOAT64, any
// point_step, extra fields ignored), and moved by the header's VIEWPOINT when it is not
// the identity.
#include "olivia/model/lidar_io.hpp"

#include <pcl/PCLPointCloud2.h>
#include <pcl/common/io.h>
#include <pcl/console/print.h>
#include <pcl/io/pcd_io.h>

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

// PCL reports problems on stderr as well as in return codes; the return codes are
// enough here, so its console is quietened once.
void quiet_pcl() {
  static std::once_flag once;
  std::call_once(once, [] { pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS); });
}

// The PCD header keywords PCL acts on, with their place in the order the format
// prescribes (COLUMNS is PCL's old name for FIELDS; DATA ends the header).
struct PcdKeyword {
  const char* name;
  int rank;
};
constexpr int kDataRank = 9;
constexpr PcdKeyword kPcdKeywords[] = {{"VERSION", 0}, {"FIELDS", 1}, {"COLUMNS", 1},  {"SIZE", 2},
                                       {"TYPE", 3},    {"COUNT", 4},  {"WIDTH", 5},    {"HEIGHT", 6},
                                       {"VIEWPOINT", 7}, {"POINTS", 8}, {"DATA", kDataRank}};

// What the pre-scan learns from a PCD header without trusting PCL with it.
struct PcdPrescan {
  std::uint64_t points = 0;
  bool has_xyz = false;
  std::string data;  // "ascii", "binary", "binary_compressed"
  // The header up to its first DATA line, as PCL must have read it too (pcd_consistent).
  std::vector<std::string> names;
  std::vector<std::uint64_t> sizes, counts;
  std::uint64_t width = 0, height = 1;
  std::size_t data_offset = 0;  // the byte after the DATA line
  // VIEWPOINT tx ty tz qw qx qy qz (the PCD default when the line is absent).
  std::array<double, 7> viewpoint = {0, 0, 0, 1, 0, 0, 0};
};

PcdPrescan prescan_pcd_header(std::string_view bytes, const std::string& field) {
  PcdPrescan out;
  std::uint64_t width = 0, height = 1, points = 0;
  std::vector<std::uint64_t> sizes, counts;
  bool saw_points = false, saw_x = false, saw_y = false, saw_z = false;
  int last_rank = -1;
  std::size_t pos = 0;
  const std::size_t header_limit = std::min<std::size_t>(bytes.size(), 1 << 16);
  while (pos < header_limit) {
    std::size_t end = bytes.find('\n', pos);
    if (end == std::string_view::npos) end = bytes.size();
    std::string line(bytes.substr(pos, end - pos));
    pos = end + 1;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    // PCL matches each keyword as a prefix of the first word ("POINTS9" is POINTS).
    auto is = [&key](const char* keyword) { return key.rfind(keyword, 0) == 0; };
    // PCL acts on every occurrence of a keyword (it sizes the cloud at each POINTS line),
    // so a header that says "POINTS 777777771" before "POINTS 12" allocated 9 GB: each
    // keyword may appear once (a fuzzer finding, SECURITY.md). They must also come in
    // the order the PCD format prescribes: PCL sizes the cloud at POINTS with the point
    // step of the FIELDS, SIZE and COUNT lines read so far, which is the step checked
    // below only when POINTS follows them. COLUMNS is PCL's old name for FIELDS.
    for (const auto& [keyword, rank] : kPcdKeywords) {
      if (!is(keyword) || rank == kDataRank) continue;
      if (rank <= last_rank)
        fail(ErrorKind::kInvalidArgument, field + ": PCD header declares " + keyword +
                                              (rank == last_rank ? " more than once" : " out of order"));
      last_rank = rank;
      break;
    }
    if (is("FIELDS") || is("COLUMNS")) {
      std::string name;
      out.names.clear();
      while (ls >> name) {
        out.names.push_back(name);
        saw_x |= name == "x";
        saw_y |= name == "y";
        saw_z |= name == "z";
      }
    } else if (is("SIZE") || is("COUNT")) {
      auto& list = is("SIZE") ? sizes : counts;
      list.clear();
      std::string tok;
      while (ls >> tok) {
        std::uint64_t v = 0;
        const auto [end, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), v);
        if (ec != std::errc() || end != tok.data() + tok.size())
          fail(ErrorKind::kInvalidArgument, field + ": PCD header has a bad " + (is("SIZE") ? "SIZE" : "COUNT"));
        list.push_back(v);
      }
    } else if (is("WIDTH")) {
      if (!(ls >> width)) fail(ErrorKind::kInvalidArgument, field + ": PCD header has a bad WIDTH");
    } else if (is("HEIGHT")) {
      if (!(ls >> height)) fail(ErrorKind::kInvalidArgument, field + ": PCD header has a bad HEIGHT");
    } else if (is("POINTS")) {
      if (!(ls >> points)) fail(ErrorKind::kInvalidArgument, field + ": PCD header has a bad POINTS");
      saw_points = true;
    } else if (is("VIEWPOINT")) {
      // Parsed here rather than taken from PCL, which reads each value with atof ("x" is 0).
      std::string tok;
      std::size_t k = 0;
      while (ls >> tok) {
        double v = 0;
        const auto [end, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), v);
        if (k >= 7 || ec != std::errc() || end != tok.data() + tok.size() || !std::isfinite(v))
          fail(ErrorKind::kInvalidArgument, field + ": PCD VIEWPOINT must be 7 finite numbers (tx ty tz qw qx qy qz)");
        out.viewpoint[k++] = v;
      }
      if (k != 7)
        fail(ErrorKind::kInvalidArgument, field + ": PCD VIEWPOINT must be 7 finite numbers (tx ty tz qw qx qy qz)");
      const auto& q = out.viewpoint;
      const double norm = std::sqrt(q[3] * q[3] + q[4] * q[4] + q[5] * q[5] + q[6] * q[6]);
      // Written with a few digits, a unit quaternion is off by ~1e-6; far off is a mistake.
      if (std::abs(norm - 1.0) > 1e-3)
        fail(ErrorKind::kInvalidArgument, field + ": PCD VIEWPOINT orientation qw qx qy qz is not a unit "
                                                  "quaternion (norm " + std::to_string(norm) + ")");
    } else if (is("DATA")) {
      ls >> out.data;
      if (width > (1ull << 32) || height > (1ull << 32))
        fail(ErrorKind::kTooLarge, field + ": PCD header declares too many points");
      out.points = saw_points ? std::max(points, width * height) : width * height;
      out.has_xyz = saw_x && saw_y && saw_z;
      out.sizes = sizes;
      out.counts = counts;
      out.width = width;
      out.height = height;
      out.data_offset = pos;
      // readHeader() allocates points x point_step bytes (SIZE x COUNT summed over the
      // fields) before any body is read: bound that by what the input can hold. A value
      // takes at least 2 bytes of ASCII and SIZE (at most 8) bytes of binary; LZF expands
      // a compressed body by less than 128x.
      std::uint64_t point_step = 0;
      for (std::size_t i = 0; i < sizes.size(); ++i) {
        const std::uint64_t count = i < counts.size() ? counts[i] : 1;
        if (sizes[i] > 8 || count > (1u << 24))
          fail(ErrorKind::kInvalidArgument, field + ": PCD header has a bad SIZE or COUNT");
        point_step += sizes[i] * count;
      }
      const std::uint64_t room = std::uint64_t{bytes.size()} * (out.data == "binary_compressed" ? 128 : 8);
      if (point_step > 0 && out.points > room / point_step)
        fail(ErrorKind::kTooLarge, field + ": PCD header declares " + std::to_string(out.points) + " points of " +
                                       std::to_string(point_step) + " bytes, more than the input can hold");
      return out;
    }
  }
  fail(ErrorKind::kInvalidArgument, field + ": not a PCD file (no DATA line in the header)");
}

// Whether the first line of an ASCII body that is not blank or a comment starts with a
// header keyword (PCL's own reader would have taken it for one: "SIZE 8 8 8" after DATA
// re-declared the sizes). Such a body is malformed, not a row of numbers.
bool body_starts_with_header_line(std::string_view body) {
  std::size_t pos = 0;
  while (pos < body.size()) {
    std::size_t end = body.find('\n', pos);
    if (end == std::string_view::npos) end = body.size();
    const std::string_view line = body.substr(pos, end - pos);
    pos = end + 1;
    const std::size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string_view::npos || line[first] == '#') continue;
    const std::string_view word = line.substr(first);
    for (const auto& k : kPcdKeywords)
      if (word.rfind(k.name, 0) == 0) return true;
    return false;
  }
  return false;
}

// PCL's readHeader() does not stop at DATA: it goes on reading lines while they start
// with a header keyword, so a body (ASCII or binary) holding a line such as "FIELDS ..."
// or "SIZE ..." re-declared the fields after the sizes were checked, and readBody*()
// then wrote past the cloud's buffer (a fuzzer finding, SECURITY.md). readHeader() now
// sees the header alone; as a second line of defence the body is only read when what
// PCL parsed is exactly the pre-scanned header, and its fields, offsets, point step and
// buffer add up.
bool pcd_consistent(const PcdPrescan& pre, const pcl::PCLPointCloud2& cloud, unsigned int data_idx) {
  if (data_idx != pre.data_offset || cloud.fields.size() != pre.names.size() || pre.sizes.size() != pre.names.size())
    return false;
  if (cloud.width != pre.width || cloud.height != pre.height) return false;
  std::uint64_t step = 0;
  for (std::size_t i = 0; i < cloud.fields.size(); ++i) {
    const auto& f = cloud.fields[i];
    const std::uint64_t count = i < pre.counts.size() ? pre.counts[i] : 1;
    const auto size = static_cast<std::uint64_t>(pcl::getFieldSize(f.datatype));
    if (f.name != pre.names[i] || f.count != count || count == 0 || size == 0 || size != pre.sizes[i] ||
        f.offset != step)
      return false;
    step += size * count;
  }
  return cloud.point_step == step && cloud.data.size() == step * pre.width * pre.height;
}

// Copies x, y, z out of `data` (size bytes), laid out as `cloud`'s header says: the
// decoded PCLPointCloud2's own buffer, or a binary PCD's body in place.
PointCloud extract_xyz(const pcl::PCLPointCloud2& cloud, const std::uint8_t* data, std::size_t size,
                       const std::string& field) {
  int offset[3] = {-1, -1, -1};
  std::uint8_t type[3] = {0, 0, 0};
  const char* names[3] = {"x", "y", "z"};
  for (const auto& f : cloud.fields) {
    for (int k = 0; k < 3; ++k) {
      if (f.name == names[k]) {
        offset[k] = static_cast<int>(f.offset);
        type[k] = f.datatype;
      }
    }
  }
  for (int k = 0; k < 3; ++k) {
    if (offset[k] < 0) fail(ErrorKind::kInvalidArgument, field + ": PCD has no '" + names[k] + "' field");
    if (type[k] != pcl::PCLPointField::FLOAT32 && type[k] != pcl::PCLPointField::FLOAT64)
      fail(ErrorKind::kUnsupported,
           field + ": PCD field '" + names[k] + "' must be float32 or float64 (TYPE F, SIZE 4 or 8)");
    const std::size_t bytes = type[k] == pcl::PCLPointField::FLOAT32 ? 4 : 8;
    if (static_cast<std::size_t>(offset[k]) + bytes > cloud.point_step)
      fail(ErrorKind::kInvalidArgument, field + ": PCD field '" + names[k] + "' lies outside a point");
  }
  const std::size_t n = static_cast<std::size_t>(cloud.width) * cloud.height;
  if (size < n * cloud.point_step)
    fail(ErrorKind::kInvalidArgument, field + ": PCD body is shorter than its header says");
  PointCloud out(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint8_t* p = data + i * cloud.point_step;
    for (int k = 0; k < 3; ++k) {
      if (type[k] == pcl::PCLPointField::FLOAT32) {
        float v;
        std::memcpy(&v, p + offset[k], 4);
        out[i][k] = v;
      } else {
        double v;
        std::memcpy(&v, p + offset[k], 8);
        out[i][k] = to_f32(v);
      }
    }
  }
  return out;
}

// The PCD convention PCL's own viewer follows: VIEWPOINT is the pose of the cloud's
// frame (the sensor's) in the frame the points are wanted in, so p becomes R(q) p + t.
// The identity (what PCL writes, and the default) leaves the cloud as it is.
void apply_viewpoint(PointCloud& cloud, const std::array<double, 7>& vp) {
  const double tx = vp[0], ty = vp[1], tz = vp[2];
  const double n = std::sqrt(vp[3] * vp[3] + vp[4] * vp[4] + vp[5] * vp[5] + vp[6] * vp[6]);
  const double w = vp[3] / n, x = vp[4] / n, y = vp[5] / n, z = vp[6] / n;
  if (tx == 0 && ty == 0 && tz == 0 && x == 0 && y == 0 && z == 0) return;  // w is +-1
  const double r[3][3] = {{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)},
                          {2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)},
                          {2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)}};
  const double t[3] = {tx, ty, tz};
  for (auto& p : cloud) {
    const double px = p[0], py = p[1], pz = p[2];
    for (int k = 0; k < 3; ++k) p[k] = static_cast<float>(r[k][0] * px + r[k][1] * py + r[k][2] * pz + t[k]);
  }
}

// A PCLPointCloud2 with three packed float32 fields, as PCL writes it.
pcl::PCLPointCloud2 to_pcl(const PointCloud& cloud) {
  pcl::PCLPointCloud2 out;
  out.height = 1;
  out.width = static_cast<std::uint32_t>(cloud.size());
  const char* names[3] = {"x", "y", "z"};
  for (int k = 0; k < 3; ++k) {
    pcl::PCLPointField f;
    f.name = names[k];
    f.offset = static_cast<std::uint32_t>(4 * k);
    f.datatype = pcl::PCLPointField::FLOAT32;
    f.count = 1;
    out.fields.push_back(f);
  }
  out.point_step = 12;
  out.row_step = 12 * out.width;
  out.is_bigendian = false;
  out.is_dense = true;
  out.data.resize(12 * cloud.size());
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    for (int k = 0; k < 3; ++k) std::memcpy(out.data.data() + 12 * i + 4 * k, &cloud[i][k], 4);
  }
  return out;
}

// Runs one PCDReader call. PCL catches its own `const char*` errors but lets others
// escape (std::out_of_range from a "DATA" line without a type, boost's parse errors);
// they are the caller's bad bytes. Running out of memory stays std::bad_alloc.
template <typename F>
int pcl_call(F&& f, const std::string& field) {
  try {
    return f();
  } catch (const std::bad_alloc&) {
    throw;
  } catch (const std::exception& e) {
    fail(ErrorKind::kInvalidArgument, field + ": PCD could not be parsed (" + e.what() + ")");
  }
}

}  // namespace

PointCloud decode_pcd(std::string_view bytes, const LidarDecodeOptions& options) {
  quiet_pcl();
  const PcdPrescan pre = prescan_pcd_header(bytes, options.field);
  if (pre.points > options.max_points && !options.drop_nonfinite)
    fail(ErrorKind::kTooLarge, options.field + ": " + std::to_string(pre.points) +
                                   " points, more than the limit of " +
                                   std::to_string(options.max_points));
  // An organised cloud with NaNs may shrink below the limit after dropping, but
  // never allocate more than 4x the limit for it.
  if (pre.points > 4 * options.max_points)
    fail(ErrorKind::kTooLarge, options.field + ": " + std::to_string(pre.points) +
                                   " points, more than the limit of " +
                                   std::to_string(options.max_points));
  if (!pre.has_xyz)
    fail(ErrorKind::kInvalidArgument, options.field + ": PCD must have fields x, y and z");

  // readHeader() gets the header alone: it goes on reading lines after DATA while they
  // start with a keyword, and a "POINTS 777777771" line in the body made it allocate
  // 9 GB after the pre-scan had passed the header (a fuzzer finding, SECURITY.md).
  std::istringstream header{std::string(bytes.substr(0, pre.data_offset)), std::ios::in | std::ios::binary};
  pcl::PCDReader reader;
  pcl::PCLPointCloud2 cloud;
  Eigen::Vector4f origin;
  Eigen::Quaternionf orientation;
  int version = 0, data_type = 0;
  unsigned int data_idx = 0;
  if (pcl_call([&] { return reader.readHeader(header, cloud, origin, orientation, version, data_type, data_idx); },
               options.field) < 0)
    fail(ErrorKind::kInvalidArgument, options.field + ": PCD header could not be parsed");
  // A DATA line that ends the input without a newline leaves PCL's tellg() at -1, which
  // it returns as the body offset; seeking there fails, and readBodyASCII() never stops
  // reading from a failed stream (it waits for eof).
  if (data_idx > bytes.size())
    fail(ErrorKind::kInvalidArgument, options.field + ": PCD header does not end with a newline after DATA");
  if (!pcd_consistent(pre, cloud, data_idx))
    fail(ErrorKind::kInvalidArgument, options.field + ": PCD header is inconsistent (FIELDS, SIZE, TYPE, COUNT, "
                                                      "WIDTH and HEIGHT do not add up, or header lines follow DATA)");
  int rc = 0;
  if (data_type == 1) {
    // Binary: the body is WIDTH x HEIGHT points of point_step bytes, exactly as PCL would
    // copy it into cloud.data (readBodyBinary is a memcpy and a NaN scan); read x, y, z
    // from the request's bytes in place instead of through that copy of the whole body.
    const std::size_t body = bytes.size() > data_idx ? bytes.size() - data_idx : 0;
    if (body < cloud.data.size())
      fail(ErrorKind::kInvalidArgument, options.field + ": PCD binary body has " +
                                            std::to_string(body) + " bytes, the header needs " +
                                            std::to_string(cloud.data.size()));
    const auto* in_place = reinterpret_cast<const std::uint8_t*>(bytes.data()) + data_idx;
    pcl::PCLPointCloud2 layout = std::move(cloud);
    layout.data = {};  // readHeader's zeroed buffer: not needed past the size checks
    PointCloud out = extract_xyz(layout, in_place, body, options.field);
    apply_viewpoint(out, pre.viewpoint);  // NaN stays NaN, for check_points to see
    check_points(out, options);
    return out;
  }
  if (data_type == 0) {
    if (body_starts_with_header_line(bytes.substr(data_idx)))
      fail(ErrorKind::kInvalidArgument, options.field + ": PCD header lines follow DATA");
    std::istringstream stream{std::string(bytes.substr(data_idx)), std::ios::in | std::ios::binary};
    rc = pcl_call([&] { return reader.readBodyASCII(stream, cloud, version); }, options.field);
  } else {
    const std::size_t body = bytes.size() > data_idx ? bytes.size() - data_idx : 0;
    if (data_type == 2) {
      if (body < 8) fail(ErrorKind::kInvalidArgument, options.field + ": PCD compressed body is truncated");
      std::uint32_t compressed = 0, uncompressed = 0;
      std::memcpy(&compressed, bytes.data() + data_idx, 4);
      std::memcpy(&uncompressed, bytes.data() + data_idx + 4, 4);
      if (body - 8 < compressed)
        fail(ErrorKind::kInvalidArgument, options.field + ": PCD compressed body is truncated");
      // PCL resizes the cloud to the stored size instead of refusing a mismatch, then
      // unpacks WIDTH x HEIGHT points from it (a read past the buffer when it is smaller).
      if (uncompressed != cloud.data.size())
        fail(ErrorKind::kInvalidArgument, options.field + ": PCD compressed body unpacks to " +
                                              std::to_string(uncompressed) + " bytes, the header needs " +
                                              std::to_string(cloud.data.size()));
    }
    const auto* map = reinterpret_cast<const unsigned char*>(bytes.data());
    rc = pcl_call([&] { return reader.readBodyBinary(map, cloud, version, data_type == 2, data_idx); },
                  options.field);
  }
  if (rc < 0) fail(ErrorKind::kInvalidArgument, options.field + ": PCD body could not be parsed");
  PointCloud out = extract_xyz(cloud, cloud.data.data(), cloud.data.size(), options.field);
  apply_viewpoint(out, pre.viewpoint);
  check_points(out, options);
  return out;
}

std::string encode_pcd(const PointCloud& cloud, PcdEncoding encoding) {
  quiet_pcl();
  const pcl::PCLPointCloud2 pc = to_pcl(cloud);
  const Eigen::Vector4f origin = Eigen::Vector4f::Zero();
  const Eigen::Quaternionf orientation = Eigen::Quaternionf::Identity();
  pcl::PCDWriter writer;
  if (encoding == PcdEncoding::kBinaryCompressed) {
    std::ostringstream os(std::ios::out | std::ios::binary);
    if (writer.writeBinaryCompressed(os, pc, origin, orientation) < 0)
      fail(ErrorKind::kInternal, "lidar: PCL could not compress the cloud");
    return std::move(os).str();
  }
  if (encoding == PcdEncoding::kBinary) {
    std::string out = writer.generateHeaderBinary(pc, origin, orientation);
    out += "DATA binary\n";  // PCL's writeBinary() adds this line itself
    out.append(reinterpret_cast<const char*>(pc.data.data()), pc.data.size());
    return out;
  }
  std::string out = writer.generateHeaderASCII(pc, origin, orientation);
  out += "DATA ascii\n";
  char line[96];
  for (const auto& p : cloud) {
    // %.9g: enough digits that every float32 reads back exactly.
    const int n = std::snprintf(line, sizeof line, "%.9g %.9g %.9g\n", p[0], p[1], p[2]);
    out.append(line, static_cast<std::size_t>(n));
  }
  return out;
}

void write_pcd(const std::filesystem::path& path, const PointCloud& cloud, PcdEncoding encoding) {
  quiet_pcl();
  const pcl::PCLPointCloud2 pc = to_pcl(cloud);
  const Eigen::Vector4f origin = Eigen::Vector4f::Zero();
  const Eigen::Quaternionf orientation = Eigen::Quaternionf::Identity();
  std::filesystem::path tmp = path;
  tmp += ".tmp";
  pcl::PCDWriter writer;
  int rc = 0;
  if (cloud.empty()) {
    // PCL refuses to write an empty cloud; an empty scan is still a valid sample.
    std::ofstream out(tmp, std::ios::binary);
    out << encode_pcd(cloud, encoding == PcdEncoding::kAscii ? PcdEncoding::kAscii : PcdEncoding::kBinary);
    rc = out ? 0 : -1;
  } else if (encoding == PcdEncoding::kAscii) {
    rc = writer.writeASCII(tmp.string(), pc, origin, orientation, 9);
  } else if (encoding == PcdEncoding::kBinary) {
    rc = writer.writeBinary(tmp.string(), pc, origin, orientation);
  } else {
    rc = writer.writeBinaryCompressed(tmp.string(), pc, origin, orientation);
  }
  if (rc < 0) fail(ErrorKind::kIo, "lidar: cannot write " + path.string());
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) fail(ErrorKind::kIo, "lidar: cannot rename to " + path.string() + ": " + ec.message());
}

PointCloud read_pcd(const std::filesystem::path& path, const LidarDecodeOptions& options) {
  return decode_pcd(read_bytes(path), options);
}

}  // namespace olivia::model
