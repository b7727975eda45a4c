// safetensors reader/writer and its errors (model/src/safetensors.cpp).
#include "olivia/model/safetensors.hpp"

#include <cstring>

#include <gtest/gtest.h>

#include "olivia/model/error.hpp"
#include "test_support.hpp"

namespace om = olivia::model;
using om::Mat;
using olivia::ErrorKind;

namespace {
std::string header_file(const std::string& json, const std::string& data) {
  std::string out(8, '\0');
  uint64_t n = json.size();
  for (int i = 0; i < 8; ++i) out[i] = static_cast<char>((n >> (8 * i)) & 0xff);
  return out + json + data;
}
// Expects a ModelError of `kind` whose message contains `needle`.
template <typename F>
void expect_error(F f, ErrorKind kind, const std::string& needle) {
  try {
    f();
    ADD_FAILURE() << "no error, expected " << needle;
  } catch (const om::ModelError& e) {
    EXPECT_EQ(e.kind(), kind) << e.what();
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}
}  // namespace

TEST(Safetensors, RoundTripF32WithMetadata) {
  olivia::test::TempDir dir;
  om::Param a({2, 3}), s(std::vector<int64_t>{});
  a.value << 1, 2, 3, 4, 5, 6;
  s.value << 4.6f;
  om::ParamList ps = {{"visual.proj", &a}, {"logit_scale", &s}};
  om::write_safetensors(dir / "m.safetensors", ps, {{"format", "pt"}});
  auto f = om::SafetensorsFile::load(dir / "m.safetensors");
  EXPECT_EQ(f.names(), (std::vector<std::string>{"logit_scale", "visual.proj"}));
  EXPECT_EQ(f.metadata().at("format"), "pt");
  EXPECT_EQ(f.info("visual.proj").shape, (std::vector<int64_t>{2, 3}));
  om::Param b({2, 3}), t(std::vector<int64_t>{});
  om::ParamList ps2 = {{"visual.proj", &b}, {"logit_scale", &t}};
  EXPECT_TRUE(f.read_all(ps2).empty());
  EXPECT_EQ(a.value, b.value);
  EXPECT_EQ(t.value(0, 0), 4.6f);
  om::Param adopt;  // empty param adopts the file's shape
  f.read_into("visual.proj", adopt);
  EXPECT_EQ(adopt.shape, (std::vector<int64_t>{2, 3}));
}

TEST(Safetensors, ReadsF16AndBF16) {
  // 1.0, -2.0, 0.5, 65504 in F16; 1.0, -2.0 in BF16
  const uint16_t h[4] = {0x3c00, 0xc000, 0x3800, 0x7bff};
  const uint16_t bf[2] = {0x3f80, 0xc000};
  std::string data(reinterpret_cast<const char*>(h), 8);
  data.append(reinterpret_cast<const char*>(bf), 4);
  const std::string json =
      R"({"h":{"dtype":"F16","shape":[2,2],"data_offsets":[0,8]},"b":{"dtype":"BF16","shape":[2],"data_offsets":[8,12]}})";
  auto f = om::SafetensorsFile::parse(header_file(json, data), "mem");
  auto v = f.read_floats("h");
  EXPECT_EQ(v, (std::vector<float>{1.0f, -2.0f, 0.5f, 65504.0f}));
  EXPECT_EQ(f.read_floats("b"), (std::vector<float>{1.0f, -2.0f}));
  EXPECT_EQ(om::f16_to_f32(0x0001), std::ldexp(1.0f, -24));  // smallest subnormal
}

TEST(Safetensors, ErrorsNameTheTensor) {
  olivia::test::TempDir dir;
  om::Param a({2, 3});
  om::ParamList ps = {{"visual.proj", &a}};
  om::write_safetensors(dir / "m.safetensors", ps);
  auto f = om::SafetensorsFile::load(dir / "m.safetensors");
  om::Param wrong({3, 2});
  expect_error([&] { f.read_into("visual.proj", wrong); }, ErrorKind::kInvalidArgument,
               "'visual.proj' has shape [2, 3], expected [3, 2]");
  om::Param missing({1});
  om::ParamList ps2 = {{"text_projection", &missing}};
  expect_error([&] { f.read_all(ps2); }, ErrorKind::kNotFound, "missing tensor 'text_projection'");
  EXPECT_EQ(f.read_all(ps2, true), (std::vector<std::string>{"text_projection"}));
  const std::string json = R"({"ids":{"dtype":"I64","shape":[1],"data_offsets":[0,8]}})";
  auto g = om::SafetensorsFile::parse(header_file(json, std::string(8, '\0')), "mem");
  expect_error([&] { g.read_floats("ids"); }, ErrorKind::kUnsupported, "'ids' has dtype I64");
  expect_error([&] { om::SafetensorsFile::load(dir / "nope.safetensors"); }, ErrorKind::kIo, "nope");
}

// Found by tests/fuzz/safetensors_fuzz: a float dimension (1e33) was converted to int64
// (undefined behaviour); a shape whose element count wraps to 0 passed the size check,
// and reading it allocated 2^64 elements. Both are corrupt headers.
TEST(Safetensors, ShapesMustBeIntegersThatFit) {
  expect_error([] { om::SafetensorsFile::parse(header_file(R"({"w":{"dtype":"F32","shape":[2,7.7e33],"data_offsets":[0,8]}})",
                                                           std::string(8, '\0')), "f"); },
               ErrorKind::kCorrupt, "shape entries must be integers");
  expect_error([] { om::SafetensorsFile::parse(header_file(R"({"w":{"dtype":"F32","shape":[2],"data_offsets":[0,8.5]}})",
                                                           std::string(8, '\0')), "f"); },
               ErrorKind::kCorrupt, "data_offsets");
  expect_error([] { om::SafetensorsFile::parse(header_file(R"({"w":{"dtype":"F32","shape":[4294967296,4294967296],"data_offsets":[0,0]}})", ""), "f"); },
               ErrorKind::kCorrupt, "too large");
  // An unknown dtype has no size check: read_into refuses it before allocating the shape.
  auto u = om::SafetensorsFile::parse(header_file(R"({"t":{"dtype":"F13","shape":[6,44967296,4294967296],"data_offsets":[0,0]}})", ""), "f");
  om::Param p;
  expect_error([&] { u.read_into("t", p); }, ErrorKind::kUnsupported, "F13");
  // A zero dimension still makes an empty tensor.
  auto f = om::SafetensorsFile::parse(header_file(R"({"w":{"dtype":"F32","shape":[3,0],"data_offsets":[0,0]}})", ""), "f");
  EXPECT_TRUE(f.read_floats("w").empty());
}

TEST(Safetensors, MalformedAndTruncatedFiles) {
  expect_error([] { om::SafetensorsFile::parse("abc", "f"); }, ErrorKind::kCorrupt, "truncated");
  std::string big = header_file("{}", "");
  big[0] = 100;  // header length beyond the file
  expect_error([&] { om::SafetensorsFile::parse(big, "f"); }, ErrorKind::kCorrupt, "exceeds the file");
  expect_error([] { om::SafetensorsFile::parse(header_file("{not json", ""), "f"); },
               ErrorKind::kCorrupt, "malformed header JSON");
  expect_error([] { om::SafetensorsFile::parse(header_file("[1,2]", ""), "f"); }, ErrorKind::kCorrupt,
               "not a JSON object");
  const std::string json = R"({"w":{"dtype":"F32","shape":[4],"data_offsets":[0,16]}})";
  expect_error([&] { om::SafetensorsFile::parse(header_file(json, std::string(8, '\0')), "f"); },
               ErrorKind::kCorrupt, "'w': data offsets [0, 16) out of range");
  const std::string json2 = R"({"w":{"dtype":"F32","shape":[3],"data_offsets":[0,16]}})";
  expect_error([&] { om::SafetensorsFile::parse(header_file(json2, std::string(16, '\0')), "f"); },
               ErrorKind::kCorrupt, "'w': 16 bytes for shape [3]");
  const std::string json3 = R"({"w":{"dtype":"F32","shape":[1]}})";
  expect_error([&] { om::SafetensorsFile::parse(header_file(json3, std::string(4, '\0')), "f"); },
               ErrorKind::kCorrupt, "'w': bad header entry");
  // a real file cut short
  om::Param a({8});
  om::ParamList ps = {{"a", &a}};
  std::string bytes = om::serialize_safetensors(ps);
  expect_error([&] { om::SafetensorsFile::parse(bytes.substr(0, bytes.size() - 4), "f"); },
               ErrorKind::kCorrupt, "'a': data offsets");
}
