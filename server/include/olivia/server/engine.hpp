// The serving side of a model version: the SC-CLIP encoders, the tokenizer, the
// planner (model/pipeline.hpp) and the text bank D_T it
// retrieves from. A ServingModel is immutable once published; the daemon swaps a
// shared_ptr to it (ModelSlot), so in-flight plans finish on the model they began on.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "olivia/model/clip.hpp"
#include "olivia/model/error.hpp"
#include "olivia/model/lidar_io.hpp"
#include "olivia/model/preprocess.hpp"
#include "olivia/model/safety.hpp"
#include "olivia/model/tokenizer.hpp"

namespace olivia::model {
class Pipeline;
}

namespace olivia::server {

// D_T for one model version: captions and their L2-normalised E_T rows. Exact cosine
// top-k (a matrix-vector product and a partial sort). Immutable once built.
class BankIndex {
 public:
  struct Entry {
    std::int64_t entry_id = 0;               // bank_entries.id
    std::optional<std::int64_t> caption_id;  // nullopt: a seed caption
    std::string text;
  };
  BankIndex() = default;
  BankIndex(std::string model_version, std::vector<Entry> entries, model::Mat rows);
  struct Hit {
    int index;
    float similarity;
  };
  // k best rows for a normalised query (1, D), best first, ties by lower index.
  std::vector<Hit> top_k(const model::RowVec& query, int k) const;
  std::size_t size() const { return entries_.size(); }
  const Entry& entry(std::size_t i) const { return entries_.at(i); }
  const std::vector<Entry>& entries() const { return entries_; }
  const model::Mat& rows() const { return rows_; }
  const std::string& model_version() const { return model_version_; }

 private:
  std::string model_version_;
  std::vector<Entry> entries_;
  model::Mat rows_;  // (N, D)
};

using Pose = std::array<double, 3>;  // x, y, phi in the robot frame

struct PlanInput {
  const model::RgbImage* image = nullptr;
  const model::PointCloud* lidar = nullptr;
  std::array<float, 3> goal{0, 0, 0};
  bool goal_has_phi = false;      // arrive with heading goal[2]
  double v = 0, omega = 0;        // the robot's velocity now (odometry, robot frame)
  bool shield = false;            // the safety shield (model/safety.hpp)
};

struct PlanOutput {
  model::RowVec image_embedding;  // E_I (1, D), normalised
  int bank_index = -1;            // into the BankIndex used; -1 when empty
  float similarity = 0;
  struct Trajectory {
    std::vector<Pose> poses;
    float score = 0;
  };
  std::vector<Trajectory> trajectories;
  int selected = 0;
  double v = 0, omega = 0;
  double pose_dt = 0.4;           // s between poses (pose j at t = j * pose_dt)
  model::GoalReport goal;
  model::ShieldReport shield;
  // milliseconds
  double t_image_encoder = 0, t_retrieve = 0, t_tpn = 0, t_tsm = 0;
};

struct ServingModel {
  std::string version;
  std::filesystem::path dir;
  nlohmann::json config;
  nlohmann::json card;
  std::shared_ptr<const model::ClipModel> clip;
  std::shared_ptr<const model::Tokenizer> tokenizer;
  model::PreprocessConfig preprocess;
  int context_length = 248;
  std::shared_ptr<const model::Pipeline> pipeline;  // TPN, TSM, NC (and the encoders above)
  std::shared_ptr<const BankIndex> bank;   // D_T embedded with this version's F_T
  std::vector<std::string> seed_captions;  // bank.jsonl of the version directory, if any

  int embed_dim() const { return clip->config().embed_dim; }
  model::RowVec embed_image(const model::RgbImage& image) const;  // (1, D), normalised
  model::Mat embed_texts(const std::vector<std::string>& texts) const;  // (N, D), normalised
  model::Mat embed_token_ids(const std::vector<std::vector<std::int32_t>>& rows) const;
  std::vector<std::vector<std::int32_t>> tokenize(const std::vector<std::string>& texts) const;
  // The whole plan on this model with `bank` (this version's bank when null).
  PlanOutput plan(const PlanInput& in, const BankIndex* bank = nullptr) const;
  // A copy of this model with another bank (the bank grows; the model does not change).
  std::shared_ptr<const ServingModel> with_bank(std::shared_ptr<const BankIndex> b) const;
};

// True when every number a plan answer carries (poses, scores, the command, the
// embedding) is finite. A plan answer never carries a NaN or an infinity.
bool plan_output_finite(const PlanOutput& out);

// Plans once on a fixed synthetic scene (a grey frame, a ring of LiDAR points, a goal
// 2 m ahead) and throws Error(kCorrupt) unless the answer is finite and has
// trajectories. Every version passes it before it loads or activates.
void smoke_plan(const ServingModel& m);

// Loads a model version directory; throws olivia::Error naming what is missing.
// The bank is left empty (the daemon attaches the stored or rebuilt one).
std::shared_ptr<const ServingModel> load_serving_model(const std::filesystem::path& dir,
                                                       const std::string& version);

// Reads seed captions: a version's bank.jsonl ({"caption"} or {"long"} a line), a
// dataset manifest.jsonl ({"caption_long", "split"}: train lines only) or a text file
// with one caption a line.
std::vector<std::string> read_seed_captions(const std::filesystem::path& file);
// The randomised subset of paper V.1: a seeded shuffle, the first n.
std::vector<std::string> random_subset(std::vector<std::string> captions, std::size_t n, std::uint64_t seed);

// Embeds texts in chunks of 64 (bounded scratch memory).
model::Mat embed_texts_chunked(const ServingModel& m, const std::vector<std::string>& texts);

}  // namespace olivia::server
