#include "train_data.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "olivia/base/sha256.hpp"
#include "olivia/model/error.hpp"
#include "olivia/model/lidar_io.hpp"
#include "olivia/model/preprocess.hpp"

namespace olivia::cli {

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

std::string file_sha256(const std::filesystem::path& p) { return "sha256:" + file_sha256_hex(p); }

namespace {
std::string read_bytes(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw model::ModelError(ErrorKind::kNotFound, p.string() + ": cannot be read");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}
}  // namespace

TrainData load_train_data(const std::filesystem::path& dir, int image_size,
                          const model::TpnConfig& tpn, int threads, std::size_t max_samples) {
  TrainData d;
  d.dir = dir;
  const auto manifest = dir / "manifest.jsonl";
  std::ifstream in(manifest);
  if (!in) throw model::ModelError(ErrorKind::kNotFound, manifest.string() + ": cannot be read");
  d.manifest_hash = file_sha256(manifest);
  std::vector<nlohmann::json> rows;
  std::string line;
  while (std::getline(in, line))
    if (!line.empty()) rows.push_back(nlohmann::json::parse(line));
  if (max_samples > 0 && rows.size() > max_samples) rows.resize(max_samples);
  d.samples.resize(rows.size());
  model::PreprocessConfig pc;
  pc.image_size = image_size;
  std::atomic<std::size_t> next{0};
  std::mutex mu;
  std::string error;
  auto work = [&]() {
    for (std::size_t i; (i = next++) < rows.size();) {
      try {
        const auto& r = rows[i];
        TrainSample& s = d.samples[i];
        s.id = r.at("id");
        s.scenario = r.value("scenario", "");
        s.split = r.value("split", "train");
        s.action = r.value("action", "");
        s.caption_long = r.value("caption_long", "");
        s.caption_short = r.value("caption_short", s.caption_long);
        const std::string img = read_bytes(dir / r.at("image").get<std::string>());
        s.image = model::preprocess_image(reinterpret_cast<const std::uint8_t*>(img.data()), img.size(), pc);
        const model::PointCloud cloud = model::read_lidar_file(dir / r.at("lidar").get<std::string>());
        s.bev = model::voxelize_bev({&cloud}, tpn);
        s.obstacles = model::obstacle_points(cloud);
        const auto& g = r.at("goal");
        s.goal = {g.at(0).get<float>(), g.at(1).get<float>(), g.size() > 2 ? g.at(2).get<float>() : 0.0f};
        for (const auto& p : r.at("expert"))
          for (int c = 0; c < 3; ++c) s.expert.push_back(p.at(c).get<float>());
        if (static_cast<int>(s.expert.size()) != 3 * tpn.poses())
          throw model::ModelError(ErrorKind::kInvalidArgument, s.id + ": expert must have 11 poses");
        s.k_star = r.value("k_star", -1);
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(mu);
        error = "sample " + std::to_string(i) + ": " + e.what();
      }
    }
  };
  std::vector<std::thread> ts;
  for (int t = 0; t < std::max(1, threads); ++t) ts.emplace_back(work);
  for (auto& t : ts) t.join();
  if (!error.empty()) throw model::ModelError(ErrorKind::kInvalidArgument, manifest.string() + ": " + error);
  for (std::size_t i = 0; i < d.samples.size(); ++i)
    (d.samples[i].split == "train" ? d.train : d.val).push_back(static_cast<int>(i));
  return d;
}

Progress::Progress(std::string label, std::size_t total)
    : label_(std::move(label)), total_(std::max<std::size_t>(1, total)), t0_(now_seconds()) {}

void Progress::update(std::size_t done, double loss) {
  const double el = now_seconds() - t0_;
  const double eta = done > 0 ? el * static_cast<double>(total_ - std::min(done, total_)) / static_cast<double>(done) : 0;
  const int width = 24;
  const int fill = static_cast<int>(width * static_cast<double>(done) / static_cast<double>(total_));
  char buf[256];
  std::snprintf(buf, sizeof buf, "\r%s [%s%s] %zu/%zu loss %.4f ETA %02d:%02d  ", label_.c_str(),
                std::string(static_cast<std::size_t>(std::min(fill, width)), '#').c_str(),
                std::string(static_cast<std::size_t>(width - std::min(fill, width)), '.').c_str(), done,
                total_, loss, static_cast<int>(eta) / 60, static_cast<int>(eta) % 60);
  std::cerr << buf << std::flush;
}

void Progress::finish(const std::string& tail) { std::cerr << " " << tail << "\n"; }

}  // namespace olivia::cli
