// Tests for model/src/lidar_io.cpp and lidar_pcd.cpp: PCD (ASCII, binary, compressed) through PCL and its
// VIEWPOINT, float32 triples and x, y, z, intensity quadruples, JSON points, ROS
// PointCloud2 messages, format sniffing, validation.
#include "olivia/model/lidar_io.hpp"

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>

#include "olivia/model/error.hpp"
#include "test_support.hpp"

namespace olivia::model {
namespace {

PointCloud sample_cloud(std::size_t n = 257) {
  PointCloud c;
  for (std::size_t i = 0; i < n; ++i) {
    const float t = static_cast<float>(i);
    c.push_back({0.1f * t + 0.123456789f, -3.25f + 0.01f * t, 1.0f / (1.0f + t)});
  }
  return c;
}

void expect_same(const PointCloud& a, const PointCloud& b, float tol = 0.0f) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i)
    for (int k = 0; k < 3; ++k) ASSERT_NEAR(a[i][k], b[i][k], tol) << "point " << i << " axis " << k;
}

ErrorKind kind_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const ModelError& e) {
    return e.kind();
  }
  ADD_FAILURE() << "no ModelError thrown";
  return ErrorKind::kInternal;
}

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const ModelError& e) {
    return e.what();
  }
  return "";
}

TEST(LidarIo, PcdBinaryRoundTripInMemory) {
  const auto c = sample_cloud();
  const std::string bytes = encode_pcd(c, PcdEncoding::kBinary);
  EXPECT_NE(bytes.find("DATA binary"), std::string::npos);
  expect_same(c, decode_pcd(bytes));
}

TEST(LidarIo, PcdAsciiRoundTripInMemory) {
  const auto c = sample_cloud();
  const std::string bytes = encode_pcd(c, PcdEncoding::kAscii);
  EXPECT_NE(bytes.find("DATA ascii"), std::string::npos);
  expect_same(c, decode_pcd(bytes));  // %.9g reads back exactly
}

TEST(LidarIo, PcdCompressedRoundTripInMemory) {
  const auto c = sample_cloud(1000);
  expect_same(c, decode_pcd(encode_pcd(c, PcdEncoding::kBinaryCompressed)));
}

TEST(LidarIo, PcdFilesWrittenByPclReadBack) {
  test::TempDir dir;
  const auto c = sample_cloud();
  for (auto enc : {PcdEncoding::kAscii, PcdEncoding::kBinary, PcdEncoding::kBinaryCompressed}) {
    std::string name = std::to_string(static_cast<int>(enc));
    name += ".pcd";
    const auto path = dir / name;
    write_pcd(path, c, enc);
    // PCL's ASCII writer keeps 9 significant digits.
    expect_same(c, read_pcd(path), enc == PcdEncoding::kAscii ? 1e-6f : 0.0f);
    expect_same(c, read_lidar_file(path), enc == PcdEncoding::kAscii ? 1e-6f : 0.0f);
  }
}

TEST(LidarIo, EmptyCloudRoundTrips) {
  test::TempDir dir;
  write_pcd(dir / "e.pcd", {});
  EXPECT_TRUE(read_pcd(dir / "e.pcd").empty());
  EXPECT_TRUE(decode_pcd(encode_pcd({}, PcdEncoding::kAscii)).empty());
}

TEST(LidarIo, HandWrittenAsciiPcdWithExtraFieldsAndDoubles) {
  const std::string pcd =
      "# .PCD v0.7 - Point Cloud Data file format\n"
      "VERSION 0.7\nFIELDS x y z intensity\nSIZE 8 8 8 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
      "WIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n"
      "1.5 -2 0.25 7\n3 4 5 0\n";
  const auto c = decode_pcd(pcd);
  ASSERT_EQ(c.size(), 2u);
  EXPECT_FLOAT_EQ(c[0][0], 1.5f);
  EXPECT_FLOAT_EQ(c[0][1], -2.0f);
  EXPECT_FLOAT_EQ(c[1][2], 5.0f);
}

TEST(LidarIo, PcdErrors) {
  EXPECT_EQ(kind_of([] { decode_pcd("hello world"); }), ErrorKind::kInvalidArgument);
  const std::string no_z =
      "VERSION 0.7\nFIELDS x y\nSIZE 4 4\nTYPE F F\nCOUNT 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2\n";
  EXPECT_EQ(kind_of([&] { decode_pcd(no_z); }), ErrorKind::kInvalidArgument);
  // A binary body shorter than the header claims.
  std::string bin = encode_pcd(sample_cloud(10), PcdEncoding::kBinary);
  bin.resize(bin.size() - 5);
  EXPECT_EQ(kind_of([&] { decode_pcd(bin); }), ErrorKind::kInvalidArgument);
  // A header that claims a huge cloud is refused before anything is allocated.
  const std::string huge =
      "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 4000000000\nHEIGHT 1000\n"
      "POINTS 4000000000\nDATA binary\n";
  EXPECT_EQ(kind_of([&] { decode_pcd(huge); }), ErrorKind::kTooLarge);
}

// Found by tests/fuzz/lidar_fuzz: a binary_compressed body whose stored sizes are zero
// made PCL unpack 12 points from an empty buffer (a SEGV); a stored size above the
// header's let PCL allocate up to 4 GiB.
TEST(LidarIo, PcdCompressedSizeMustMatchTheHeader) {
  const std::string good = encode_pcd(sample_cloud(12), PcdEncoding::kBinaryCompressed);
  const std::size_t body = good.find("DATA binary_compressed\n") + 23;
  ASSERT_LT(body + 8, good.size());
  std::string zero = good;
  zero.replace(body, 8, std::string(8, '\0'));  // compressed and uncompressed size 0
  EXPECT_EQ(kind_of([&] { decode_pcd(zero); }), ErrorKind::kInvalidArgument);
  std::string big = good;
  big.replace(body + 4, 4, std::string("\xff\xff\xff\x7f", 4));  // unpacks to 2 GiB
  EXPECT_EQ(kind_of([&] { decode_pcd(big); }), ErrorKind::kInvalidArgument);
  EXPECT_NE(message_of([&] { decode_pcd(big); }).find("the header needs 144"), std::string::npos);
}

// Found by tests/fuzz/lidar_fuzz: without a newline after DATA, PCL reports the body at
// offset 2^32 - 1 and its ASCII reader looped forever on the failed seek.
TEST(LidarIo, PcdDataLineWithoutNewlineIsRejected) {
  const std::string pcd =
      "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii";
  EXPECT_EQ(kind_of([&] { decode_pcd(pcd); }), ErrorKind::kInvalidArgument);
  EXPECT_EQ(kind_of([&] { decode_lidar(pcd); }), ErrorKind::kInvalidArgument);
}

// Found by tests/fuzz/lidar_fuzz (a heap overflow only valgrind pinned down: PCL is not
// instrumented, ASan saw a corrupted chunk later): PCL's header reader goes on after DATA
// while lines start with a keyword, so a body that re-declares FIELDS and SIZE made
// readBodyASCII write past the cloud's buffer. Any header line after DATA is refused, and
// so is a header whose sizes, counts and dimensions do not add up.
TEST(LidarIo, PcdHeaderLinesAfterDataAreRejected) {
  const std::string head = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\n"
                           "POINTS 2\nDATA ascii\n";
  for (const std::string body : {"FIELDS x y z w\nSIZE 8 8 8 8\nTYPE F F F F\nCOUNT 1 1 1 1\n1 2 3 4\n5 6 7 8\n",
                                 "SIZE 8 8 8\n1 2 3\n4 5 6\n", "WIDTH 9\n1 2 3\n4 5 6\n",
                                 "COUNT 3 3 3\n1 2 3\n4 5 6\n"}) {
    EXPECT_EQ(kind_of([&] { decode_pcd(head + body); }), ErrorKind::kInvalidArgument) << body;
  }
  // PCL's header reader only ever sees the header: a binary body whose bytes happen to
  // spell a header line is read as the 4 points of floats it is.
  std::string bin = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 4\nHEIGHT 1\n"
                    "POINTS 4\nDATA binary\nSIZE 8 8 8\n";
  bin.resize(bin.size() + 64, '\0');
  EXPECT_EQ(decode_pcd(bin).size(), 4u);
  // Found by tests/fuzz/lidar_fuzz in CI: a "POINTS 777777771" line after DATA made PCL
  // allocate 9 GB once the pre-scan had passed the header, in ASCII and binary bodies.
  for (const char* kind : {"ascii", "binary"}) {
    std::string big = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\n"
                      "POINTS 1\nDATA ";
    big += kind;
    big += "\nPOINTS 777777771\n1 2 3\n";
    const std::string msg = message_of([&] { decode_pcd(big); });
    if (std::string(kind) == "ascii")
      EXPECT_NE(msg.find("header lines follow DATA"), std::string::npos) << msg;
    else
      EXPECT_EQ(msg, "") << "a binary body is bytes, decoded";
  }
  // Well-formed files still decode.
  const auto ok = decode_pcd(head + "1 2 3\n4 5 6\n");
  ASSERT_EQ(ok.size(), 2u);
  EXPECT_FLOAT_EQ(ok[1][2], 6.0f);
}

// Found by tests/fuzz/lidar_fuzz: PCL sizes the cloud at every POINTS line, so a large
// POINTS followed by a small one allocated gigabytes. Each keyword may appear once.
TEST(LidarIo, PcdKeywordsMayAppearOnce) {
  const std::string pcd = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\n"
                          "POINTS 777777771\nPOINTS 1\nDATA ascii\n1 2 3\n";
  EXPECT_EQ(kind_of([&] { decode_pcd(pcd); }), ErrorKind::kInvalidArgument);
  const std::string twice_fields = "VERSION 0.7\nFIELDS x y z\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                                   "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3\n";
  EXPECT_EQ(kind_of([&] { decode_pcd(twice_fields); }), ErrorKind::kInvalidArgument);
  // COLUMNS is PCL's old name for FIELDS: it counts as a second FIELDS line.
  const std::string columns = "VERSION 0.7\nFIELDS x y z\nCOLUMNS a b c d e f g h\nSIZE 4 4 4\nTYPE F F F\n"
                              "COUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3\n";
  EXPECT_NE(message_of([&] { decode_pcd(columns); }).find("COLUMNS more than once"), std::string::npos);
}

// PCL sizes the cloud at POINTS with the point step of the lines read so far: a POINTS
// line before SIZE and COUNT could allocate far more than the pre-scan checked. The
// keywords must come in the PCD format's order.
TEST(LidarIo, PcdKeywordsMustComeInOrder) {
  const std::string early = "VERSION 0.7\nFIELDS x y z\nPOINTS 1\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                            "WIDTH 1\nHEIGHT 1\nDATA ascii\n1 2 3\n";
  EXPECT_NE(message_of([&] { decode_pcd(early); }).find("SIZE out of order"), std::string::npos);
  const std::string swapped = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nHEIGHT 1\n"
                              "WIDTH 1\nPOINTS 1\nDATA ascii\n1 2 3\n";
  EXPECT_EQ(kind_of([&] { decode_pcd(swapped); }), ErrorKind::kInvalidArgument);
  // Optional lines may be left out: no VERSION, COUNT, HEIGHT or VIEWPOINT.
  const auto ok = decode_pcd("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 2 3\n");
  ASSERT_EQ(ok.size(), 1u);
  EXPECT_FLOAT_EQ(ok[0][2], 3.0f);
}

// Found by tests/fuzz/lidar_fuzz: a "DATA" line without its type made PCL's header
// reader throw std::out_of_range, which escaped as a non-olivia error.
TEST(LidarIo, PclExceptionsBecomeModelErrors) {
  const std::string pcd = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\n"
                          "POINTS 1\nDATA_\nDATA ascii\n1 2 3\n";
  EXPECT_EQ(kind_of([&] { decode_pcd(pcd); }), ErrorKind::kInvalidArgument);
}

// Found by tests/fuzz/lidar_fuzz: PCL sized the cloud from SIZE x COUNT before reading
// the body, so a SIZE too large for an integer (read by PCL as 2^31 - 1) made it
// allocate 24 GiB for 12 points.
TEST(LidarIo, PcdSizeAndCountAreBoundedByTheInput) {
  const std::string head = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 ";
  const std::string tail = "\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 12\nHEIGHT 1\nPOINTS 12\nDATA ascii\n1 2 3\n";
  EXPECT_EQ(kind_of([&] { decode_pcd(head + "4222222222222222222222222" + tail); }), ErrorKind::kInvalidArgument);
  EXPECT_EQ(kind_of([&] { decode_pcd(head + "4x" + tail); }), ErrorKind::kInvalidArgument);
  const std::string many = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1000000\nWIDTH 12\n"
                           "HEIGHT 1\nPOINTS 12\nDATA binary\n";
  EXPECT_EQ(kind_of([&] { decode_pcd(many); }), ErrorKind::kTooLarge);
  // PCL reads "POINTS9..." as POINTS: the pre-scan must see the same keywords.
  const std::string prefixed = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\n"
                               "HEIGHT 1\nPOINTSX 99999999999\nDATA binary\n";
  EXPECT_EQ(kind_of([&] { decode_pcd(prefixed); }), ErrorKind::kTooLarge);
}

TEST(LidarIo, XyzF32DecodesAndRejectsBadLength) {
  const auto c = sample_cloud(10);
  expect_same(c, decode_xyz_f32(encode_xyz_f32(c)));
  const std::string bad(1001, '\0');
  EXPECT_EQ(kind_of([&] { decode_xyz_f32(bad); }), ErrorKind::kInvalidArgument);
  EXPECT_EQ(message_of([&] { decode_xyz_f32(bad); }),
            "lidar: expected float32 xyz triples, got 1001 bytes");
  EXPECT_TRUE(decode_xyz_f32("").empty());
}

TEST(LidarIo, RejectsNanAndInfNamingTheField) {
  for (float bad : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(),
                    -std::numeric_limits<float>::infinity()}) {
    auto c = sample_cloud(5);
    c[3][1] = bad;
    LidarDecodeOptions o;
    o.field = "scan";
    const std::string msg = message_of([&] { decode_xyz_f32(encode_xyz_f32(c), o); });
    EXPECT_EQ(msg, "scan.points[3][1] is not a finite number");
    EXPECT_EQ(kind_of([&] { decode_pcd(encode_pcd(c, PcdEncoding::kBinary)); }), ErrorKind::kInvalidArgument);
    EXPECT_EQ(kind_of([&] { decode_pcd(encode_pcd(c, PcdEncoding::kAscii)); }), ErrorKind::kInvalidArgument);
    o.drop_nonfinite = true;
    EXPECT_EQ(decode_pcd(encode_pcd(c, PcdEncoding::kBinary), o).size(), 4u);
  }
}

TEST(LidarIo, RejectsTooManyPoints) {
  const auto c = sample_cloud(100);
  LidarDecodeOptions o;
  o.max_points = 99;
  EXPECT_EQ(kind_of([&] { decode_pcd(encode_pcd(c), o); }), ErrorKind::kTooLarge);
  EXPECT_EQ(kind_of([&] { decode_xyz_f32(encode_xyz_f32(c), o); }), ErrorKind::kTooLarge);
  nlohmann::json j = nlohmann::json::array();
  for (const auto& p : c) j.push_back({p[0], p[1], p[2]});
  EXPECT_EQ(kind_of([&] { decode_json_points(j, o); }), ErrorKind::kTooLarge);
  o.max_points = 100;
  EXPECT_EQ(decode_pcd(encode_pcd(c), o).size(), 100u);
  EXPECT_EQ(decode_json_points(j, o).size(), 100u);
}

TEST(LidarIo, JsonPoints) {
  const auto c = decode_lidar(R"([[1, 2, 3], [4.5, -1, 0]])", LidarFormat::kJson);
  ASSERT_EQ(c.size(), 2u);
  EXPECT_FLOAT_EQ(c[1][0], 4.5f);
  EXPECT_EQ(decode_lidar(R"({"points": [[1, 2, 3]]})").size(), 1u);
  EXPECT_EQ(message_of([] { decode_lidar(R"([[1, 2, 3], [1, 2]])"); }), "lidar[1]: expected [x, y, z]");
  EXPECT_EQ(message_of([] { decode_lidar(R"([[1, "a", 3]])"); }), "lidar[0][1] is not a number");
  EXPECT_EQ(kind_of([] { decode_lidar("[1, 2", LidarFormat::kJson); }), ErrorKind::kInvalidArgument);
  EXPECT_EQ(kind_of([] { decode_lidar(R"([[1e39, 0, 0]])"); }), ErrorKind::kInvalidArgument);
}

// A PCD's VIEWPOINT is the pose of its frame in the robot frame: a point p comes back as
// R(q) p + t, here a quarter turn about z and a shift of (1, 2, 3).
TEST(LidarIo, PcdViewpointMovesThePoints) {
  const std::string head =
      "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\n";
  const std::string quarter = "VIEWPOINT 1 2 3 0.70710678 0 0 0.70710678\n";
  const auto c = decode_pcd(head + quarter + "POINTS 2\nDATA ascii\n1 0 0\n0 1 0.5\n");
  ASSERT_EQ(c.size(), 2u);
  const PointCloud want = {{1, 3, 3}, {0, 2, 3.5f}};
  expect_same(want, c, 1e-6f);
  // The same in a binary body (read in place) and a compressed one: PCL writes the
  // identity, which is swapped for the viewpoint above.
  const PointCloud src = {{1, 0, 0}, {0, 1, 0.5f}};
  for (auto enc : {PcdEncoding::kBinary, PcdEncoding::kBinaryCompressed}) {
    std::string bytes = encode_pcd(src, enc);
    const std::string identity = "VIEWPOINT 0 0 0 1 0 0 0\n";
    const auto at = bytes.find(identity);
    ASSERT_NE(at, std::string::npos) << bytes.substr(0, 200);
    bytes.replace(at, identity.size(), quarter);
    expect_same(want, decode_pcd(bytes), 1e-6f);
  }
  // A translation alone, and the identity written by PCL leaves points exactly as they are.
  const auto moved = decode_pcd(head + "VIEWPOINT -0.5 0 0.25 1 0 0 0\nPOINTS 2\nDATA ascii\n1 0 0\n0 1 0.5\n");
  expect_same(PointCloud{{0.5f, 0, 0.25f}, {-0.5f, 1, 0.75f}}, moved);
  const auto s = sample_cloud();
  expect_same(s, decode_pcd(encode_pcd(s, PcdEncoding::kBinary)));
  // A half turn about x written with a negative qw: the same rotation.
  const auto flipped = decode_pcd(head + "VIEWPOINT 0 0 0 0 -1 0 0\nPOINTS 2\nDATA ascii\n1 0 0\n0 1 0.5\n");
  expect_same(PointCloud{{1, 0, 0}, {0, -1, -0.5f}}, flipped, 1e-6f);
}

TEST(LidarIo, PcdViewpointMustBeAPose) {
  const std::string head = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\n";
  const std::string tail = "\nPOINTS 1\nDATA ascii\n1 2 3\n";
  for (const char* bad : {"VIEWPOINT 0 0 0 1 0 0", "VIEWPOINT 0 0 0 1 0 0 0 0", "VIEWPOINT 0 0 0 1 0 0 x",
                          "VIEWPOINT 0 0 nan 1 0 0 0", "VIEWPOINT 0 0 0 0 0 0 0", "VIEWPOINT 0 0 0 2 0 0 0"}) {
    const std::string msg = message_of([&] { decode_pcd(head + bad + tail); });
    EXPECT_NE(msg.find("lidar: PCD VIEWPOINT"), std::string::npos) << bad << ": " << msg;
  }
  EXPECT_NE(message_of([&] { decode_pcd(head + "VIEWPOINT 0 0 0 0.5 0 0 0" + tail); }).find("not a unit quaternion"),
            std::string::npos);
  // Printed with few digits, a unit quaternion is still one.
  EXPECT_EQ(decode_pcd(head + "VIEWPOINT 0 0 0 0.7071 0 0 0.7071" + tail).size(), 1u);
}

// KITTI's velodyne .bin: x, y, z, intensity as float32. 48 bytes are 3 such points, not
// the 4 triples xyz_f32 would read.
TEST(LidarIo, XyziF32SkipsTheIntensity) {
  const float raw[12] = {1, 2, 3, 0.5f, -4, 5.5f, 0.25f, 0.9f, 7, 8, 9, 0};
  const std::string bytes(reinterpret_cast<const char*>(raw), sizeof raw);
  const auto c = decode_xyzi_f32(bytes);
  expect_same(PointCloud{{1, 2, 3}, {-4, 5.5f, 0.25f}, {7, 8, 9}}, c);
  expect_same(c, decode_lidar(bytes, LidarFormat::kXyziF32));
  EXPECT_EQ(decode_lidar(bytes, LidarFormat::kXyzF32).size(), 4u);
  EXPECT_EQ(message_of([] { decode_xyzi_f32(std::string(36, '\0')); }),
            "lidar: expected float32 x, y, z, intensity quadruples (16 bytes a point), got 36 bytes");
  EXPECT_TRUE(decode_xyzi_f32("").empty());
  LidarDecodeOptions o;
  o.max_points = 2;
  EXPECT_EQ(kind_of([&] { decode_xyzi_f32(bytes, o); }), ErrorKind::kTooLarge);
  float nan_raw[4] = {1, std::numeric_limits<float>::quiet_NaN(), 3, 0};
  const std::string with_nan(reinterpret_cast<const char*>(nan_raw), sizeof nan_raw);
  EXPECT_EQ(message_of([&] { decode_xyzi_f32(with_nan); }), "lidar.points[0][1] is not a finite number");
  // A NaN intensity is not a coordinate: nothing checks it.
  nan_raw[1] = 2;
  nan_raw[3] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(decode_xyzi_f32(std::string(reinterpret_cast<const char*>(nan_raw), sizeof nan_raw)).size(), 1u);
  EXPECT_EQ(lidar_format_from_content_type("application/x-xyzi-f32"), LidarFormat::kXyziF32);
}

// PCD is recognised by its header, whatever the caller says the media type is.
TEST(LidarIo, LooksLikePcd) {
  for (const char* yes : {"# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n", "VERSION .7\nFIELDS x y z\n",
                          "FIELDS x y z\n", "\n  # .PCD v.7\n", "# written by hand\n# scan 12\nVERSION 0.7\n",
                          "#\n\nFIELDS x y z\n"})
    EXPECT_TRUE(looks_like_pcd(yes)) << yes;
  for (const char* no : {"", "#", "# a comment, then nothing", "#x\nfoo\n", "[[1, 2, 3]]", "{\"points\": []}",
                         "VERSIO", "fields x y z\n"})
    EXPECT_FALSE(looks_like_pcd(no)) << no;
  // float32 triples whose first byte is '#' (0x23) are not PCD.
  const PointCloud c = {{std::bit_cast<float>(std::uint32_t{0x3f800023}), 2, 3}};
  const std::string xyz = encode_xyz_f32(c);
  ASSERT_EQ(xyz[0], '#');
  EXPECT_FALSE(looks_like_pcd(xyz));
  expect_same(c, decode_lidar(xyz));
  for (const auto& pcd : {encode_pcd(sample_cloud(3), PcdEncoding::kAscii), encode_pcd(sample_cloud(3)),
                          encode_pcd(sample_cloud(3), PcdEncoding::kBinaryCompressed)})
    EXPECT_TRUE(looks_like_pcd(pcd));
  const std::string commented = "# by hand\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\n"
                                "DATA ascii\n1 2 3\n";
  EXPECT_EQ(decode_lidar(commented).size(), 1u);
}

// ---- ROS sensor_msgs/PointCloud2 ----------------------------------------------------

// A PointCloud2 message of `pts` as a ROS bridge sends it (layout as JSON; its data
// beside it): x, y, z as FLOAT32 or FLOAT64, an intensity FLOAT32 after them, points of
// `pad` extra bytes, rows of `row_pad` extra bytes.
struct Pc2 {
  nlohmann::json layout;
  std::string data;
};
Pc2 make_pc2(const PointCloud& pts, std::uint32_t height, bool f64, bool big, std::uint32_t pad = 0,
             std::uint32_t row_pad = 0) {
  const std::uint32_t size = f64 ? 8 : 4;
  const std::uint32_t step = 3 * size + 4 + pad;
  const auto width = static_cast<std::uint32_t>(pts.size() / height);
  const std::uint32_t row_step = step * width + row_pad;
  Pc2 m;
  m.layout = {{"header", {{"frame_id", "base_link"}, {"stamp", {{"sec", 12}, {"nanosec", 5}}}}},
              {"height", height},
              {"width", width},
              {"fields",
               {{{"name", "x"}, {"offset", 0}, {"datatype", f64 ? 8 : 7}, {"count", 1}},
                {{"name", "y"}, {"offset", size}, {"datatype", f64 ? 8 : 7}, {"count", 1}},
                {{"name", "z"}, {"offset", 2 * size}, {"datatype", f64 ? 8 : 7}, {"count", 1}},
                {{"name", "intensity"}, {"offset", 3 * size}, {"datatype", 7}, {"count", 1}}}},
              {"is_bigendian", big},
              {"point_step", step},
              {"row_step", row_step},
              {"is_dense", true}};
  m.data.assign(static_cast<std::size_t>(row_step) * height, '\x5a');  // padding is noise
  auto put = [&](std::size_t at, const void* v, std::size_t n) {
    char b[8];
    std::memcpy(b, v, n);
    if (big != (std::endian::native == std::endian::big))
      for (std::size_t i = 0; i < n / 2; ++i) std::swap(b[i], b[n - 1 - i]);
    std::memcpy(m.data.data() + at, b, n);
  };
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const std::size_t at = (i / width) * row_step + (i % width) * step;
    for (int k = 0; k < 3; ++k) {
      if (f64) {
        const double v = pts[i][k];
        put(at + 8 * k, &v, 8);
      } else {
        put(at + 4 * k, &pts[i][k], 4);
      }
    }
    const float intensity = 100.0f;
    put(at + 3 * size, &intensity, 4);
  }
  return m;
}

PointCloud decode_pc2(const Pc2& m, const LidarDecodeOptions& o = {}) {
  return decode_pointcloud2(pointcloud2_layout_from_json(m.layout, o), m.data, o);
}

TEST(LidarIo, PointCloud2BothTypesAndByteOrders) {
  const auto c = sample_cloud(24);
  for (bool f64 : {false, true}) {
    for (bool big : {false, true}) {
      // Unorganised, packed; organised (4 rows of 6) with padded points and rows.
      SCOPED_TRACE(std::string(f64 ? "FLOAT64" : "FLOAT32") + (big ? " big-endian" : " little-endian"));
      expect_same(c, decode_pc2(make_pc2(c, 1, f64, big)));
      expect_same(c, decode_pc2(make_pc2(c, 4, f64, big, 4, 12)));
    }
  }
  // The layout as JSON text, as a ROS bridge sends it (its integers parse as unsigned).
  const auto m = make_pc2(c, 2, false, false);
  const auto parsed = nlohmann::json::parse(m.layout.dump());
  expect_same(c, decode_pointcloud2(pointcloud2_layout_from_json(parsed), m.data));
  // Longer data than the layout needs is read as far as it goes; optional members default.
  auto loose = make_pc2(c, 1, false, false);
  loose.data += "tail";
  loose.layout.erase("row_step");
  loose.layout.erase("is_bigendian");
  loose.layout.erase("is_dense");
  expect_same(c, decode_pc2(loose));
  // x, y, z in any order and place within a point.
  auto shuffled = make_pc2(c, 1, false, false);
  std::swap(shuffled.layout["fields"][0]["name"], shuffled.layout["fields"][2]["name"]);
  const auto s = decode_pc2(shuffled);
  ASSERT_EQ(s.size(), c.size());
  EXPECT_FLOAT_EQ(s[5][0], c[5][2]);
  EXPECT_FLOAT_EQ(s[5][2], c[5][0]);
  // An empty message is an empty cloud.
  auto empty = make_pc2({}, 1, false, false);
  EXPECT_TRUE(decode_pc2(empty).empty());
}

TEST(LidarIo, PointCloud2SkipsInvalidPointsUnlessDense) {
  auto c = sample_cloud(12);
  c[3][0] = std::numeric_limits<float>::quiet_NaN();
  c[7] = {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::quiet_NaN(),
          std::numeric_limits<float>::quiet_NaN()};
  c[9][2] = std::numeric_limits<float>::infinity();
  for (bool f64 : {false, true}) {
    auto m = make_pc2(c, 3, f64, true);
    const std::string msg = message_of([&] { decode_pc2(m); });
    EXPECT_EQ(msg, "lidar.data: point 3 (row 0, column 3) has a NaN or infinite coordinate, and is_dense is true");
    m.layout["is_dense"] = false;
    const auto kept = decode_pc2(m);
    ASSERT_EQ(kept.size(), 9u);
    EXPECT_FLOAT_EQ(kept[3][1], c[4][1]);
    // The limit counts the points kept: 9 pass a limit of 9, not of 8.
    LidarDecodeOptions o;
    o.max_points = 9;
    EXPECT_EQ(decode_pc2(m, o).size(), 9u);
    o.max_points = 8;
    EXPECT_EQ(kind_of([&] { decode_pc2(m, o); }), ErrorKind::kTooLarge);
  }
  // A FLOAT64 coordinate beyond float's range is not finite either.
  PointCloud one = {{1, 2, 3}};
  auto m = make_pc2(one, 1, true, false);
  const double huge = 1e300;
  std::memcpy(m.data.data() + 8, &huge, 8);
  EXPECT_NE(message_of([&] { decode_pc2(m); }).find("is_dense is true"), std::string::npos);
  m.layout["is_dense"] = false;
  EXPECT_TRUE(decode_pc2(m).empty());
}

TEST(LidarIo, PointCloud2LayoutErrorsNameTheField) {
  const auto c = sample_cloud(8);
  auto expect_error = [&](const std::function<void(Pc2&)>& change, const std::string& want,
                          ErrorKind kind = ErrorKind::kInvalidArgument) {
    auto m = make_pc2(c, 2, false, false);
    change(m);
    LidarDecodeOptions o;
    o.field = "scan";
    EXPECT_EQ(kind_of([&] { decode_pc2(m, o); }), kind) << want;
    const std::string msg = message_of([&] { decode_pc2(m, o); });
    EXPECT_EQ(msg.rfind(want, 0), 0u) << "message '" << msg << "' should start with '" << want << "'";
  };
  expect_error([](Pc2& m) { m.layout.erase("point_step"); }, "scan.point_step: missing");
  expect_error([](Pc2& m) { m.layout["width"] = -1; }, "scan.width: -1 is outside");
  expect_error([](Pc2& m) { m.layout["height"] = 4294967296ll; }, "scan.height: 4294967296 is outside");
  expect_error([](Pc2& m) { m.layout["height"] = 1.5; }, "scan.height: expected an unsigned integer");
  expect_error([](Pc2& m) { m.layout["is_dense"] = 1; }, "scan.is_dense: expected true or false");
  expect_error([](Pc2& m) { m.layout["fields"] = "xyz"; }, "scan.fields: expected an array");
  expect_error([](Pc2& m) { m.layout["fields"][1] = 3; }, "scan.fields[1]: expected an object");
  expect_error([](Pc2& m) { m.layout["fields"][1].erase("offset"); }, "scan.fields[1].offset: missing");
  expect_error([](Pc2& m) { m.layout["fields"][3]["offset"] = 13; }, "scan.fields[3]: 'intensity' ends at byte 17");
  expect_error([](Pc2& m) { m.layout["fields"][3]["count"] = 2; }, "scan.fields[3]: 'intensity' ends at byte 20");
  expect_error([](Pc2& m) { m.layout["fields"][0]["datatype"] = 2; },
               "scan.fields[0].datatype: 'x' must be FLOAT32 (7) or FLOAT64 (8), got 2 (UINT8)");
  expect_error([](Pc2& m) { m.layout["fields"][3]["datatype"] = 9; }, "scan.fields[3].datatype: 9 is not");
  expect_error([](Pc2& m) { m.layout["fields"][2]["name"] = "x"; }, "scan.fields[2].name: 'x' appears twice");
  expect_error([](Pc2& m) { m.layout["fields"][2]["name"] = "w"; }, "scan.fields: no 'z' field");
  expect_error([](Pc2& m) { m.layout["fields"][1]["count"] = 0; }, "scan.fields[1].count");
  expect_error([](Pc2& m) { m.layout["point_step"] = 15; }, "scan.fields[3]: 'intensity' ends at byte 16");
  expect_error([](Pc2& m) { m.layout["row_step"] = 63; }, "scan.row_step: 63 is less than point_step x width (64)");
  expect_error([](Pc2& m) { m.data.pop_back(); }, "scan.data: 127 bytes, the layout needs 128");
  // Rows longer than the points say: the data must hold every row.
  expect_error([](Pc2& m) { m.layout["row_step"] = 100; }, "scan.data: 128 bytes, the layout needs 164");
  // A header that declares a huge cloud is refused on the data it lacks, before any allocation.
  expect_error(
      [](Pc2& m) {
        m.layout["width"] = 65536;
        m.layout["height"] = 65536;
        m.layout["row_step"] = 16 * 65536;
      },
      "scan.data: 128 bytes, the layout needs");
  expect_error([](Pc2& m) { m.layout = nlohmann::json::array(); }, "scan: expected a sensor_msgs/PointCloud2 object");
  // More points than the limit.
  auto m = make_pc2(sample_cloud(100), 1, false, false);
  LidarDecodeOptions o;
  o.max_points = 99;
  EXPECT_EQ(kind_of([&] { decode_pc2(m, o); }), ErrorKind::kTooLarge);
  o.max_points = 100;
  EXPECT_EQ(decode_pc2(m, o).size(), 100u);
}

// A layout built by hand (not through pointcloud2_layout_from_json) is checked as well.
TEST(LidarIo, PointCloud2HandBuiltLayoutIsChecked) {
  PointCloud2Layout l;
  l.width = 2;
  l.point_step = 12;
  l.row_step = 24;
  l.fields = {{"x", 0, 7, 1}, {"y", 4, 7, 1}, {"z", 8, 8, 1}};  // z as FLOAT64 overruns the point
  const std::string data(24, '\0');
  EXPECT_NE(message_of([&] { decode_pointcloud2(l, data); }).find("'z' lies outside point_step"), std::string::npos);
  l.fields[2].datatype = 7;
  EXPECT_EQ(decode_pointcloud2(l, data).size(), 2u);
  l.row_step = 20;
  EXPECT_EQ(kind_of([&] { decode_pointcloud2(l, data); }), ErrorKind::kInvalidArgument);
}

TEST(LidarIo, AutoDetectAndContentTypes) {
  const auto c = sample_cloud(4);
  expect_same(c, decode_lidar(encode_pcd(c, PcdEncoding::kBinary)));
  expect_same(c, decode_lidar(encode_pcd(c, PcdEncoding::kAscii)));
  expect_same(c, decode_lidar(encode_xyz_f32(c)));
  EXPECT_EQ(lidar_format_from_content_type("application/x-pcd"), LidarFormat::kPcd);
  EXPECT_EQ(lidar_format_from_content_type("application/json; charset=utf-8"), LidarFormat::kJson);
  EXPECT_EQ(lidar_format_from_content_type("application/octet-stream"), LidarFormat::kXyzF32);
  EXPECT_EQ(lidar_format_from_content_type("image/png"), LidarFormat::kAuto);
}

}  // namespace
}  // namespace olivia::model
