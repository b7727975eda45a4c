// Tests for model/src/lidar_io.cpp: PCD (ASCII, binary, compressed) through PCL,
// float32 triples, JSON points, validation.
#include "olivia/model/lidar_io.hpp"

#include <gtest/gtest.h>

#include <cmath>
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
