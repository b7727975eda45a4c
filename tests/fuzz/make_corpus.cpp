// Writes the seed corpus of the fuzz harnesses (tests/fuzz/corpus/<name>/) with the
// project's own encoders: encode_pcd / encode_xyz_f32 (PCL's writer), the safetensors
// serialiser, OpenCV's PNG and JPEG encoders (as sim/ uses them), and request bodies
// built from those. Run by hand after a change to a format, then commit the files:
//   cmake --build --preset fuzz --target fuzz_make_corpus
//   build/fuzz/tests/fuzz/fuzz_make_corpus tests/fuzz/corpus
// Each seed of the lidar and image harnesses starts with the harness's flag byte.
#include "fuzz_util.hpp"
#include "olivia/model/lidar_io.hpp"
#include "olivia/model/safetensors.hpp"
#include "olivia/model/tensor.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;
namespace m = olivia::model;
using olivia::fuzz::base64;

fs::path g_root;

void put(const std::string& harness, const std::string& name, const std::string& bytes) {
  const fs::path dir = g_root / harness;
  fs::create_directories(dir);
  std::ofstream(dir / name, std::ios::binary) << bytes;
}


// x, y, z, intensity float32 (little-endian, as on x86 and ARM robots).
std::string xyzi(const m::PointCloud& c) {
  std::string out;
  for (std::size_t i = 0; i < c.size(); ++i) {
    const float v[4] = {c[i][0], c[i][1], c[i][2], 0.1f * static_cast<float>(i % 10)};
    out.append(reinterpret_cast<const char*>(v), sizeof v);
  }
  return out;
}

// A sensor_msgs/PointCloud2 of `c` in `height` rows: its layout as one line of JSON and
// its data bytes. x, y, z FLOAT32 or FLOAT64 in the given byte order, then a FLOAT32
// intensity; point `nan_at` (if any) is NaN and the cloud then not dense.
struct Pc2Seed {
  std::string layout, data;
};
Pc2Seed pointcloud2(const m::PointCloud& c, std::uint32_t height, bool f64, bool big, long nan_at = -1) {
  const std::uint32_t size = f64 ? 8 : 4, step = 3 * size + 4;
  const auto width = static_cast<std::uint32_t>(c.size() / height);
  const int type = f64 ? 8 : 7;
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "{\"height\": %u, \"width\": %u, \"fields\": [{\"name\": \"x\", \"offset\": 0, \"datatype\": %d, "
                "\"count\": 1}, {\"name\": \"y\", \"offset\": %u, \"datatype\": %d, \"count\": 1}, {\"name\": \"z\", "
                "\"offset\": %u, \"datatype\": %d, \"count\": 1}, {\"name\": \"intensity\", \"offset\": %u, "
                "\"datatype\": 7, \"count\": 1}], \"is_bigendian\": %s, \"point_step\": %u, \"row_step\": %u, "
                "\"is_dense\": %s",
                height, width, type, size, type, 2 * size, type, 3 * size, big ? "true" : "false", step, step * width,
                nan_at < 0 ? "true" : "false");
  Pc2Seed s{buf, {}};
  auto put = [&](const void* v, std::size_t n) {
    char b[8];
    std::memcpy(b, v, n);
    if (big) std::reverse(b, b + n);  // the corpus writer runs on little-endian machines
    s.data.append(b, n);
  };
  for (std::size_t i = 0; i < c.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      const float f = static_cast<long>(i) == nan_at ? NAN : c[i][k];
      if (f64) {
        const double d = f;
        put(&d, 8);
      } else {
        put(&f, 4);
      }
    }
    const float intensity = 1.0f;
    put(&intensity, 4);
  }
  return s;
}

m::PointCloud ring(int n) {
  m::PointCloud c;
  for (int i = 0; i < n; ++i) {
    const float a = 6.2831853f * static_cast<float>(i) / static_cast<float>(n);
    c.push_back({3.0f * std::cos(a), 3.0f * std::sin(a), 0.25f * static_cast<float>(i % 3)});
  }
  return c;
}

// A small image with a gradient and a block, `channels` 1, 3 or 4 (OpenCV's BGR order).
cv::Mat picture(int w, int h, int channels) {
  cv::Mat img(h, w, CV_8UC(channels));
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < channels; ++c) {
        const bool block = x > w / 3 && x < w / 2 && y > h / 4;
        img.ptr<std::uint8_t>(y)[x * channels + c] = static_cast<std::uint8_t>(block ? 200 - 60 * c : (x * 9 + y * 5 + c * 40) & 0xff);
      }
  return img;
}

std::string encode(const cv::Mat& img, const char* ext, std::vector<int> params = {}) {
  std::vector<std::uint8_t> buf;
  if (!cv::imencode(ext, img, buf, params)) throw std::runtime_error(std::string("imencode failed: ") + ext);
  return std::string(buf.begin(), buf.end());
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s CORPUS_DIR (tests/fuzz/corpus)\n", argv[0]);
    return 2;
  }
  g_root = argv[1];

  // lidar: flag byte 0 (reject non-finite, default limit), then the payload.
  const auto cloud = ring(12);
  const std::string f0(1, '\0');
  put("lidar", "ascii.pcd", f0 + m::encode_pcd(cloud, m::PcdEncoding::kAscii));
  put("lidar", "binary.pcd", f0 + m::encode_pcd(cloud, m::PcdEncoding::kBinary));
  put("lidar", "compressed.pcd", f0 + m::encode_pcd(cloud, m::PcdEncoding::kBinaryCompressed));
  put("lidar", "points.xyz", f0 + m::encode_xyz_f32(cloud));
  put("lidar", "points.json", f0 + "{\"points\": [[1.5, -2, 0.25], [0, 0, 0], [3e1, 1e-3, -4]]}");
  put("lidar", "fields.pcd",
      std::string(1, '\x01') +
          "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 8 8 8 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
          "WIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n1 2 3 0.5\nnan 0 0 1\n");
  // A sensor's pose in the robot frame: a quarter turn about z, then up 0.4 m.
  put("lidar", "viewpoint.pcd",
      f0 + "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 1\n"
           "VIEWPOINT 0.2 0 0.4 0.70710678 0 0 0.70710678\nPOINTS 3\nDATA ascii\n1 0 0\n0 2 -0.1\n3 3 0.5\n");
  put("lidar", "points.xyzi", f0 + xyzi(cloud));
  // PointCloud2: the layout line, a newline, the data (lidar_fuzz.cpp).
  for (const auto& [name, seed] :
       {std::pair<const char*, Pc2Seed>{"pointcloud2-f32.pc2", pointcloud2(cloud, 1, false, false)},
        {"pointcloud2-f64-be-organised.pc2", pointcloud2(cloud, 3, true, true, 5)}}) {
    put("lidar", name, f0 + seed.layout + "}\n" + seed.data);
  }

  // image: flag byte 0 (1 Mpx limit, 4096 px side, 32 px output, PIL bicubic).
  put("image", "rgb.png", f0 + encode(picture(20, 14, 3), ".png"));
  put("image", "grey.png", f0 + encode(picture(9, 17, 1), ".png"));
  put("image", "rgba.png", f0 + encode(picture(12, 12, 4), ".png"));
  put("image", "rgb.jpg", f0 + encode(picture(24, 16, 3), ".jpg", {cv::IMWRITE_JPEG_QUALITY, 80}));
  put("image", "grey.jpg", f0 + encode(picture(16, 16, 1), ".jpg"));
  put("image", "progressive.jpg",
      std::string(1, '\x08') + encode(picture(33, 21, 3), ".jpg", {cv::IMWRITE_JPEG_PROGRESSIVE, 1}));

  // safetensors: two F32 tensors and metadata, plus F16 / BF16 hand-made.
  {
    m::Param a({2, 3}), s(std::vector<int64_t>{});
    a.value << 1, 2, 3, 4, 5, 6;
    s.value << 4.6f;
    put("safetensors", "f32.safetensors",
        m::serialize_safetensors({{"visual.proj", &a}, {"logit_scale", &s}}, {{"format", "pt"}}));
    const std::string header =
        R"({"h":{"dtype":"F16","shape":[2,2],"data_offsets":[0,8]},"b":{"dtype":"BF16","shape":[2],"data_offsets":[8,12]},"__metadata__":{"k":"v"}})";
    std::string file(8, '\0');
    for (int i = 0; i < 8; ++i) file[static_cast<std::size_t>(i)] = static_cast<char>((header.size() >> (8 * i)) & 0xff);
    file += header;
    file += std::string("\x00\x3c\x00\xc0\x00\x38\xff\x7b\x80\x3f\x00\xc0", 12);
    put("safetensors", "f16_bf16.safetensors", file);
  }

  // tokenizer: captions, HTML entities, ligatures, invalid UTF-8.
  put("tokenizer", "caption.txt", "A person walks towards the robot in a narrow hallway.");
  put("tokenizer", "entities.txt", "&amp;lt;b&amp;gt; caf&eacute; &#x1F600; &hellip; don't <|endoftext|>");
  put("tokenizer", "unicode.txt", "\xef\xac\x81nd \xef\xbc\xa1\xef\xbc\xa2 \xe2\x80\x9cquoted\xe2\x80\x9d e\xcc\x81 \xce\xa3\xce\xbf\xcf\x86\xce\xaf\xce\xb1 123");
  put("tokenizer", "invalid.txt", std::string("ok \xff\xfe \xc3 \xe2\x82 \xed\xa0\x80 end"));

  // request: route byte (kTargets index in request_fuzz.cpp), then a JSON body.
  const std::string png = base64(encode(picture(16, 12, 3), ".png"));
  const std::string jpg = base64(encode(picture(16, 12, 3), ".jpg"));
  const std::string xyz = base64(m::encode_xyz_f32(ring(16)));
  const std::string pcd = base64(m::encode_pcd(ring(8), m::PcdEncoding::kBinary));
  const std::string xyzi16 = base64(xyzi(ring(16)));
  const auto pc2 = pointcloud2(ring(16), 2, false, false, 3);
  auto req = [&](const char* name, char route, const std::string& body) { put("request", name, std::string(1, route) + body); };
  req("plan_xyz.json", 0,
      R"({"image": ")" + png + R"(", "lidar": {"format": "xyz_f32", "data": ")" + xyz +
          R"("}, "goal": {"x": 4.0, "y": 0.5, "phi": 0.0}, "robot_id": "jackal-3", "store": false})");
  req("plan_pcd.json", 0,
      R"({"image": ")" + jpg + R"(", "lidar": {"format": "pcd", "data": ")" + pcd + R"("}, "goal": [1, 2]})");
  req("plan_xyzi.json", 0,
      R"({"image": ")" + png + R"(", "lidar": {"format": "xyzi_f32", "data": ")" + xyzi16 + R"("}, "goal": [2, 0]})");
  // A ROS bridge's message as is: no "format", a header, the data in base64.
  req("plan_pointcloud2.json", 0,
      R"({"image": ")" + png + R"(", "lidar": )" + pc2.layout +
          R"(, "header": {"frame_id": "base_link", "stamp": {"sec": 1, "nanosec": 0}}, "data": ")" + base64(pc2.data) +
          R"("}, "goal": {"x": 3, "y": 0}})");
  req("plan_points.json", 0,
      R"({"image": "data:image/png;base64,)" + png + R"(", "lidar": {"points": [[1, 0, 0.2], [0, 1, 0.2]]}, "goal": {"x": -3, "y": 1}})");
  req("retrieve.json", 1, R"({"image": ")" + png + R"(", "k": 3})");
  req("embed_image.json", 2, R"({"images": [")" + png + R"(", ")" + jpg + R"("]})");
  req("embed_text.json", 3, R"({"texts": ["a person walks towards the robot", "an empty corridor"]})");
  req("embed_ids.json", 3, R"({"token_ids": [[49406, 320, 49407], [1, 2, 3]]})");
  req("upload.json", 4, R"({"image": ")" + jpg + R"(", "robot_id": "jackal-1"})");
  req("caption.json", 5, R"({"long": "two people talk near the door", "short": "people at the door", "source": "operator:fuzz"})");
  req("import.jsonl", 6,
      "{\"image_id\": 1, \"long\": \"a crowd in the hall\", \"short\": \"crowd\"}\n"
      "{\"image_sha256\": \"00\", \"long\": \"x\", \"short\": \"y\", \"status\": \"pending\", \"source\": \"teacher:m\"}\n");
  req("patch.json", 7, R"({"long": "a corridor with a person", "short": "person", "status": "accepted"})");
  std::printf("wrote the seeds under %s\n", g_root.string().c_str());
  return 0;
}
