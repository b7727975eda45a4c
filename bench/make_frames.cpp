// make_frames: camera frames of a robot's real sensor size with LiDAR of realistic size,
// as a data set directory that bench/load/make_bodies.py turns into plan bodies (the
// many-robots load run with real-size frames: bench/load/robots.sh FRAMES=640x480|1920x1080,
// BENCHMARKS.md "Real-size camera frames").
//
//   make_frames --size 640x480|1920x1080 --out DIR [--points N] [--count N] [--beams B]
//               [--noise SIGMA] [--quality Q] [--seed S]
//
// Frame i is the sim camera in `narrow_hallway` world seed S + i (default 3, the world of
// pipeline_bench's BM_PlanFrame), rendered at the given size and encoded as JPEG (quality
// 90), with 6 grey levels of sensor noise by default (BM_PlanFrame's `_noise6` rows: a
// JPEG of a real camera's size in bytes), and a B-beam LiDAR scan of N points as xyz_f32
// bytes (defaults: 20,000 points of 16 beams up to 640x480, 130,000 of 64 beams above;
// bench/camera_frames.hpp). Writes DIR/images/frame-NNN.jpg, DIR/lidar/scan-NNN.f32 and
// DIR/manifest.jsonl (one {"image", "lidar", "goal"} line per frame, paths relative to DIR,
// the goal in the robot frame as `olivia sim generate` writes it).
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <stdexcept>
#include <string>

#include <nlohmann/json.hpp>

#include "camera_frames.hpp"

namespace fs = std::filesystem;

namespace {

struct Options {
  int width = 0, height = 0;
  std::size_t points = 0;  // 0: by size
  int beams = 0;           // 0: by points
  int count = 8;
  double noise = 6.0;
  int quality = 90;
  std::uint64_t seed = 3;
  fs::path out;
  bool help = false;
};

const char* kUsage =
    "usage: make_frames --size WIDTHxHEIGHT --out DIR [--points N] [--count N] [--beams B]\n"
    "                   [--noise SIGMA] [--quality Q] [--seed S]\n"
    "  --size     camera frame size, e.g. 640x480 or 1920x1080\n"
    "  --out      output directory (images/, lidar/, manifest.jsonl)\n"
    "  --points   LiDAR points per scan (default 20000 up to 640x480, else 130000)\n"
    "  --count    frames to write (default 8)\n"
    "  --beams    LiDAR channels (default 16 up to 40k points, 64 up to 160k, else 128)\n"
    "  --noise    camera sensor noise in grey levels, > 0 (default 6; the sim's own is 1.5)\n"
    "  --quality  JPEG quality (default 90)\n"
    "  --seed     world seed of the first frame (default 3)\n";

long long to_int(const std::string& flag, const std::string& v, long long lo, long long hi) {
  std::size_t used = 0;
  long long n = 0;
  try {
    n = std::stoll(v, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != v.size() || v.empty() || n < lo || n > hi) {
    throw std::invalid_argument(flag + ": '" + v + "' is not an integer in [" + std::to_string(lo) + ", " +
                                std::to_string(hi) + "]");
  }
  return n;
}

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "-h" || flag == "--help") {
      o.help = true;
      return o;
    }
    if (i + 1 >= argc) throw std::invalid_argument(flag + ": needs a value");
    const std::string v = argv[++i];
    if (flag == "--size") {
      const auto x = v.find('x');
      if (x == std::string::npos) throw std::invalid_argument("--size: '" + v + "' is not WIDTHxHEIGHT");
      o.width = static_cast<int>(to_int("--size width", v.substr(0, x), 16, 8192));
      o.height = static_cast<int>(to_int("--size height", v.substr(x + 1), 16, 8192));
    } else if (flag == "--out") {
      o.out = v;
    } else if (flag == "--points") {
      o.points = static_cast<std::size_t>(to_int(flag, v, 1, 10'000'000));
    } else if (flag == "--count") {
      o.count = static_cast<int>(to_int(flag, v, 1, 10'000));
    } else if (flag == "--beams") {
      o.beams = static_cast<int>(to_int(flag, v, 1, 256));
    } else if (flag == "--noise") {
      std::size_t used = 0;
      try {
        o.noise = std::stod(v, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used == 0 || used != v.size()) throw std::invalid_argument("--noise: '" + v + "' is not a number");
      if (!(o.noise > 0 && o.noise <= 64)) throw std::invalid_argument("--noise: '" + v + "' is not in (0, 64]");
    } else if (flag == "--quality") {
      o.quality = static_cast<int>(to_int(flag, v, 1, 100));
    } else if (flag == "--seed") {
      o.seed = static_cast<std::uint64_t>(to_int(flag, v, 0, 1'000'000'000));
    } else {
      throw std::invalid_argument("unknown option '" + flag + "'");
    }
  }
  if (o.width == 0) throw std::invalid_argument("--size: missing");
  if (o.out.empty()) throw std::invalid_argument("--out: missing");
  if (o.points == 0) o.points = o.width * o.height <= 640 * 480 ? 20'000 : 130'000;
  if (o.beams == 0) o.beams = o.points <= 40'000 ? 16 : o.points <= 160'000 ? 64 : 128;
  return o;
}

void write_file(const fs::path& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!f) throw std::runtime_error("cannot write " + path.string());
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const Options o = parse(argc, argv);
    if (o.help) {
      std::cout << kUsage;
      return 0;
    }
    fs::create_directories(o.out / "images");
    fs::create_directories(o.out / "lidar");
    std::ofstream manifest(o.out / "manifest.jsonl", std::ios::trunc);
    std::size_t image_bytes = 0, lidar_bytes = 0;
    for (int i = 0; i < o.count; ++i) {
      const auto frame = olivia::bench::make_camera_frame(o.width, o.height, true, o.beams, o.points, o.noise,
                                                          o.seed + static_cast<std::uint64_t>(i), o.quality);
      char stem[32];
      std::snprintf(stem, sizeof stem, "%03d", i);
      const std::string image = std::string("images/frame-") + stem + ".jpg";
      const std::string lidar = std::string("lidar/scan-") + stem + ".f32";
      write_file(o.out / image, frame.image);
      write_file(o.out / lidar, frame.lidar_xyz);
      manifest << nlohmann::json{{"image", image}, {"lidar", lidar}, {"goal", frame.goal}}.dump() << '\n';
      image_bytes += frame.image.size();
      lidar_bytes += frame.lidar_xyz.size();
    }
    if (!manifest.flush()) throw std::runtime_error("cannot write " + (o.out / "manifest.jsonl").string());
    std::cerr << o.count << " frames " << o.width << "x" << o.height << " (JPEG q" << o.quality << ", noise "
              << o.noise << ", mean " << image_bytes / 1024 / static_cast<std::size_t>(o.count) << " KB) + "
              << o.points << " points of " << o.beams << " beams (xyz_f32, "
              << lidar_bytes / 1024 / static_cast<std::size_t>(o.count) << " KB) in " << o.out.string() << "\n";
    return 0;
  } catch (const std::invalid_argument& e) {
    std::cerr << "make_frames: " << e.what() << "\n" << kUsage;
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "make_frames: " << e.what() << "\n";
    return 1;
  }
}
