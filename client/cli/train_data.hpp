// Training data for `olivia train` and `olivia eval --table2`: a data set
// directory (ARCHITECTURE.md "Datasets": manifest.jsonl, images/, lidar/) read
// into memory, already preprocessed for the lite model (CLIP image planes, BEV
// grids, goal features, expert trajectories, captions).
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "olivia/model/clearance.hpp"
#include "olivia/model/tensor.hpp"
#include "olivia/model/tpn.hpp"

namespace olivia::cli {

struct TrainSample {
  std::string id, scenario, split, action, caption_long, caption_short;
  std::vector<float> image;       // (3, R, R) CLIP-normalised
  model::Mat bev;                 // (G*G, 4)
  std::array<float, 3> goal{};    // robot frame
  std::vector<float> expert;      // 3 * 11
  model::ObstaclePoints obstacles;  // the LiDAR's obstacle points, for the clearance loss
  int k_star = -1;
};

struct TrainData {
  std::filesystem::path dir;
  std::string manifest_hash;  // "sha256:..." of manifest.jsonl
  std::vector<TrainSample> samples;
  std::vector<int> train, val;  // indices by split
};

// Reads `dir` (threads: decode in parallel, deterministic order). max_samples 0 = all.
TrainData load_train_data(const std::filesystem::path& dir, int image_size,
                          const model::TpnConfig& tpn, int threads, std::size_t max_samples = 0);

// "sha256:<hex>" of the file's bytes (olivia/base/sha256.hpp).
std::string file_sha256(const std::filesystem::path& p);

// Progress bar on stderr: "\r<label> [#####.....] 12/40 loss 0.1234 ETA 01:23".
class Progress {
 public:
  Progress(std::string label, std::size_t total);
  void update(std::size_t done, double loss);
  void finish(const std::string& tail);
 private:
  std::string label_;
  std::size_t total_;
  double t0_;
};
double now_seconds();

}  // namespace olivia::cli
