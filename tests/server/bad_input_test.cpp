// Every kind of bad input gets a 4xx error JSON naming the field, over the real
// server: never a crash, never a 500.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "daemon_helpers.hpp"
#include "server_fixture.hpp"

namespace olivia::server {
namespace {

using nlohmann::json;
using olivia::test::b64;

class BadInput : public ::testing::Test {
 protected:
  void SetUp() override {
    ServerConfig cfg;
    cfg.model_dir = olivia::test::write_lite_model(models_ / "v0001").string();
    cfg.max_lidar_points = 1000;
    cfg.max_image_pixels = 1'000'000;
    cfg.max_body_bytes = 2 << 20;
    fixture_ = std::make_unique<olivia::test::ServerFixture>(cfg);
  }
  // POSTs body and expects `status` with an error JSON whose message mentions `field`.
  void expect(const std::string& path, const std::string& body, int status, const std::string& field,
              const std::string& content_type = "application/json") {
    auto c = fixture_->client();
    auto r = c.Post(path.c_str(), body, content_type.c_str());
    ASSERT_TRUE(r) << path;
    EXPECT_EQ(r->status, status) << path << " " << body.substr(0, 200) << " -> " << r->body;
    auto j = json::parse(r->body, nullptr, false);
    ASSERT_TRUE(j.is_object()) << r->body;
    EXPECT_EQ(j["error"]["code"], r->status);
    const std::string msg = j["error"]["message"];
    EXPECT_NE(msg.find(field), std::string::npos) << "message '" << msg << "' should name " << field;
  }
  json plan() { return olivia::test::plan_body(1, false); }
  olivia::test::TempDir models_;
  std::unique_ptr<olivia::test::ServerFixture> fixture_;
};

TEST_F(BadInput, MalformedJsonWrongTypesAndMissingFields) {
  expect("/v1/plan", "{\"image\": ", 400, "body");
  expect("/v1/plan", "[1, 2]", 400, "body");
  expect("/v1/plan", "", 400, "body");
  auto p = plan();
  p.erase("image");
  expect("/v1/plan", p.dump(), 400, "image");
  p = plan();
  p["image"] = 12;
  expect("/v1/plan", p.dump(), 400, "image");
  p = plan();
  p.erase("goal");
  expect("/v1/plan", p.dump(), 400, "goal");
  p = plan();
  p["goal"]["x"] = "far";
  expect("/v1/plan", p.dump(), 400, "goal.x");
  p = plan();
  p["store"] = "yes";
  expect("/v1/plan", p.dump(), 400, "store");
  p = plan();
  p["image"] = "!!!not base64!!!";
  expect("/v1/plan", p.dump(), 400, "image");
  expect("/v1/plan", plan().dump(), 415, "body", "application/xml");
  expect("/v1/retrieve", json{{"image", plan()["image"]}, {"k", 0}}.dump(), 400, "k");
  expect("/v1/retrieve", json{{"image", plan()["image"]}, {"k", 100000}}.dump(), 400, "k");
  expect("/v1/embed/text", R"({"texts": "one"})", 400, "texts");
  expect("/v1/embed/text", R"({"texts": [1]})", 400, "texts[0]");
  expect("/v1/embed/image", R"({"images": [42]})", 400, "images[0]");
  expect("/v1/jobs", R"({"kind": 3})", 400, "kind");
}

// base64 as encoders write it (padded or not, line-wrapped, URL-safe, a data URL)
// decodes to the same image; a '=' before the end, a stray byte and a dangling
// character are refused with the field's name.
TEST_F(BadInput, Base64VariantsAndErrors) {
  const std::string plain = plan()["image"];
  ASSERT_GT(plain.size(), 200u);
  std::string unpadded = plain;
  while (!unpadded.empty() && unpadded.back() == '=') unpadded.pop_back();
  std::string wrapped;
  for (std::size_t i = 0; i < plain.size(); i += 76) wrapped += plain.substr(i, 76) + "\r\n";
  std::string urlsafe = unpadded;
  for (auto& c : urlsafe) c = c == '+' ? '-' : c == '/' ? '_' : c;
  const std::vector<std::string> variants = {plain, unpadded, wrapped, urlsafe, "data:image/png;base64," + plain,
                                             " \t" + plain + "\n"};
  auto c = fixture_->client();
  auto r = c.Post("/v1/embed/image", json{{"images", variants}}.dump(), "application/json");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  const auto e = json::parse(r->body)["embeddings"];
  ASSERT_EQ(e.size(), variants.size());
  for (std::size_t i = 1; i < variants.size(); ++i) EXPECT_EQ(e[i], e[0]) << "variant " << i;

  auto bad = [&](std::string image) {
    auto p = plan();
    p["image"] = std::move(image);
    expect("/v1/plan", p.dump(), 400, "image");
  };
  bad(plain.substr(0, 40) + "=" + plain.substr(40));    // padding inside
  bad(plain.substr(0, 100) + "*" + plain.substr(100));  // not in either alphabet
  bad(unpadded.substr(0, unpadded.size() / 4 * 4) + "Q");  // one character left over
  bad(plain + "===");                                   // too much padding
}

TEST_F(BadInput, LidarBytesPointsAndFormats) {
  auto p = plan();
  p["lidar"]["data"] = b64(std::string(1001, '\0'));
  expect("/v1/plan", p.dump(), 400, "1001 bytes");
  p = plan();
  p["lidar"] = {{"points", {{1.0, 2.0}}}};
  expect("/v1/plan", p.dump(), 400, "lidar");
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  p = plan();
  p["lidar"]["data"] = b64(olivia::test::xyz_bytes({{1, 2, 3}, {nan, 0, 0}}));
  expect("/v1/plan", p.dump(), 400, "lidar");
  p = plan();
  p["lidar"]["data"] = b64(olivia::test::xyz_bytes({{inf, 0, 0}}));
  expect("/v1/plan", p.dump(), 400, "lidar");
  p = plan();
  p["lidar"]["data"] = b64(olivia::test::xyz_bytes(olivia::test::ring_points(1001)));
  expect("/v1/plan", p.dump(), 413, "lidar");
  p = plan();
  p["lidar"] = {{"format", "las"}, {"data", ""}};
  expect("/v1/plan", p.dump(), 400, "lidar.format");
  p = plan();
  p["lidar"] = {{"format", "pcd"}, {"data", b64("# .PCD v0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 9\n")}};
  expect("/v1/plan", p.dump(), 400, "lidar");
  // Valid PCD (ASCII) and JSON points pass.
  p = plan();
  p["lidar"] = {{"format", "pcd"},
                {"data", b64("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\n"
                             "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n1 2 0.5\n3 -1 0.2\n")}};
  auto ok = fixture_->client().Post("/v1/plan", p.dump(), "application/json");
  EXPECT_EQ(ok->status, 200) << ok->body;
  EXPECT_EQ(json::parse(ok->body)["lidar_points"], 2);
  p = plan();
  p["lidar"] = {{"points", {{1.0, 2.0, 0.1}, {2.0, 0.0, 0.3}}}};
  ok = fixture_->client().Post("/v1/plan", p.dump(), "application/json");
  EXPECT_EQ(ok->status, 200) << ok->body;
}

TEST_F(BadInput, CorruptEmptyAndGigapixelImages) {
  auto p = plan();
  p["image"] = "";
  expect("/v1/plan", p.dump(), 400, "image");
  p["image"] = b64("this is not an image at all");
  expect("/v1/plan", p.dump(), 415, "image");
  auto png = olivia::test::synthetic_frame(3);
  p["image"] = b64(png.substr(0, png.size() / 2));  // truncated
  expect("/v1/plan", p.dump(), 400, "image");
  // A PNG header claiming 100000 x 100000 pixels: refused before decoding.
  std::string huge = "\x89PNG\r\n\x1a\n";
  std::string ihdr;
  olivia::test::put_be32(ihdr, 100000);
  olivia::test::put_be32(ihdr, 100000);
  ihdr += std::string("\x08\x02\x00\x00\x00", 5);
  olivia::test::png_chunk(huge, "IHDR", ihdr);
  olivia::test::png_chunk(huge, "IEND", "");
  p["image"] = b64(huge);
  expect("/v1/plan", p.dump(), 413, "image");
  expect("/v1/images", json{{"images", {b64("GIF89a....")}}}.dump(), 415, "images[0]");
}

TEST_F(BadInput, OversizeAndChunkedBodies) {
  auto c = fixture_->client();
  std::string big(3 << 20, 'x');
  auto r = c.Post("/v1/plan", big, "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 413);
  // Chunked, no Content-Length: the limit still holds.
  std::size_t sent = 0;
  auto chunked = c.Post(
      "/v1/plan",
      [&](size_t, httplib::DataSink& sink) {
        std::string piece(64 << 10, 'y');
        if (sent > (4u << 20)) {
          sink.done();
          return true;
        }
        sent += piece.size();
        return sink.write(piece.data(), piece.size());
      },
      "application/json");
  if (chunked) {
    EXPECT_EQ(chunked->status, 413);
  }
}

TEST_F(BadInput, UnknownIdsAre404WithTheirName) {
  auto c = fixture_->client();
  for (const char* path : {"/v1/images/424242", "/v1/images/424242/content", "/v1/captions/424242", "/v1/jobs/424242",
                           "/v1/jobs/424242/events", "/v1/models/v0404", "/v1/images/abc"}) {
    auto r = c.Get(path);
    ASSERT_TRUE(r) << path;
    EXPECT_EQ(r->status, 404) << path << " " << r->body;
    EXPECT_EQ(json::parse(r->body)["error"]["type"], "not_found");
  }
  expect("/v1/images/424242/captions", R"({"long": "l", "short": "s"})", 404, "image 424242");
  expect("/v1/jobs/424242/cancel", "", 404, "job 424242");
  auto patch = c.Patch("/v1/captions/424242", R"({"status": "accepted"})", "application/json");
  EXPECT_EQ(patch->status, 404);
  auto bad_q = c.Get("/v1/images?status=lost");
  EXPECT_EQ(bad_q->status, 400);
  EXPECT_NE(bad_q->body.find("status"), std::string::npos);
  auto bad_limit = c.Get("/v1/captions?limit=-3");
  EXPECT_EQ(bad_limit->status, 400);
}

TEST_F(BadInput, MultipartPlanAndItsErrors) {
  auto c = fixture_->client();
  const auto png = olivia::test::synthetic_frame(8);
  httplib::MultipartFormDataItems ok = {
      {"image", png, "frame.png", "image/png"},
      {"lidar", olivia::test::xyz_bytes(olivia::test::ring_points(10)), "scan.bin", "application/octet-stream"},
      {"goal", R"({"x": 3, "y": 0})", "", "application/json"},
      {"store", "false", "", ""}};
  auto r = c.Post("/v1/plan", ok);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  httplib::MultipartFormDataItems odd = {{"image", png, "frame.png", "image/png"},
                                         {"lidar", std::string(25, '\0'), "scan.bin", "application/octet-stream"},
                                         {"goal", R"({"x": 3, "y": 0})", "", ""}};
  auto bad = c.Post("/v1/plan", odd);
  EXPECT_EQ(bad->status, 400);
  EXPECT_NE(bad->body.find("25 bytes"), std::string::npos) << bad->body;
  httplib::MultipartFormDataItems noimg = {{"goal", R"({"x": 3, "y": 0})", "", ""}};
  auto missing = c.Post("/v1/plan", noimg);
  EXPECT_EQ(missing->status, 400);
  EXPECT_NE(missing->body.find("image"), std::string::npos);
}

}  // namespace
}  // namespace olivia::server
