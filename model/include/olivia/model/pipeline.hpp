// The inference pipeline of OLiVia-Nav (paper Fig. 1): image -> E_I (SCIE) ->
// cosine top-1 caption in the text bank D_T -> E_T; LiDAR + goal + E_I -> TPN ->
// K trajectories; TSM(E_T, trajectories) -> scores -> tau*; PID -> (v, omega).
//
// A Pipeline is immutable once loaded: plan(), embed_*() and retrieve() are const,
// allocate their own scratch and may be called from many threads at once on one
// shared_ptr<const Pipeline> (the daemon swaps the pointer after a fine-tune).
//
// A model version directory (ARCHITECTURE.md "A model version"):
//   config.json        {"clip": {...}, "tpn": TpnConfig, "tsm": TsmConfig,
//                       "controller": {...}, "inputs": {"zero_image", "zero_lidar",
//                       "zero_goal", "zero_text"}, "preprocess": {"image_size"},
//                       "tokenizer": {"context_length"}}
//   model.safetensors  CLIP names + tpn.* + tsm.*
//   merges.txt         BPE merges (CLIP format)
//   card.json          provenance
//   bank.jsonl         optional seed captions of D_T, one {"caption": "..."} a line;
//                      embedded with this version's F_T at load, unless
//   bank.safetensors   (optional) holds their embeddings ("embeddings" (N, D)) with a
//                      fingerprint of the text encoder, merges, context and captions
//                      they were computed with: used only when it matches exactly.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "olivia/model/clip.hpp"
#include "olivia/model/controller.hpp"
#include "olivia/model/lidar_io.hpp"
#include "olivia/model/preprocess.hpp"
#include "olivia/model/text_bank.hpp"
#include "olivia/model/tokenizer.hpp"
#include "olivia/model/safety.hpp"
#include "olivia/model/tpn.hpp"
#include "olivia/model/tsm.hpp"

namespace olivia::model {

// Inputs zeroed for ablations (paper Table II); the same flags were used in training.
struct InputMask {
  bool zero_image = false;  // E_I := 0 in the TPN (retrieval still uses the image)
  bool zero_lidar = false;  // the BEV grid := 0
  bool zero_goal = false;
  bool zero_text = false;   // E_T := 0 in the TSM
  TpnInputMask tpn() const { return {zero_image, zero_lidar, zero_goal}; }
};
void to_json(nlohmann::json& j, const InputMask& m);
void from_json(const nlohmann::json& j, InputMask& m);

struct PipelineConfig {
  TpnConfig tpn;
  TsmConfig tsm;
  ControllerConfig controller;
  GoalConfig goal;      // goals as robots give them (safety.hpp)
  ShieldConfig shield;  // the safety shield, when a request asks for it
  InputMask inputs;
  int context_length = 248;  // tokenizer
  int image_size = 64;       // preprocessing (from the CLIP config)
};

// One plan request. Give the image either encoded (PNG/JPEG bytes) or decoded.
struct PlanRequest {
  const std::uint8_t* image_bytes = nullptr;  // encoded image ...
  std::size_t image_size = 0;
  const RgbImage* image = nullptr;            // ... or a decoded RGB image
  const RowVec* image_embedding = nullptr;    // ... or E_I already computed (1, D), normalised
  const PointCloud* lidar = nullptr;          // robot frame, metres (nullptr: empty)
  std::array<float, 3> goal{0, 0, 0};         // x, y, phi in the robot frame
  const TextBank* bank = nullptr;             // nullptr: the version's own bank
  double v_now = 0, omega_now = 0;            // the robot's velocity now (odometry; REP 103)
  bool goal_has_phi = false;                  // arrive with heading goal[2]
  bool shield = false;                        // veto trajectories that pass LiDAR points
};

struct PlanTimings {  // milliseconds
  double decode = 0, image_encoder = 0, retrieve = 0, tpn = 0, tsm = 0, total = 0;
};

struct ScoredTrajectory {
  std::vector<Pose3> poses;  // P poses, pose 0 = (0, 0, 0)
  float score = 0;           // TSM logit
  float probability = 0;     // softmax over the K scores
};

struct PlanResult {
  RowVec image_embedding;           // E_I (1, D), L2-normalised
  int caption_index = -1;           // into the bank; -1 when the bank is empty
  std::string caption;              // the retrieved caption
  float caption_similarity = 0;     // cosine
  std::vector<ScoredTrajectory> trajectories;  // K
  int selected = 0;                 // argmax score
  VelocityCommand command;          // (v, omega) from the NC, or the goal / shield command
  GoalReport goal;                  // distance, bearing, mode (reached, ...)
  ShieldReport shield;              // enabled = false when the request did not ask for it
  bool clamped = false;             // some trajectory was cut at the goal
  PlanTimings timings;
};

class Pipeline {
 public:
  // Loads a model version directory. Throws ModelError naming the missing or
  // malformed file / tensor.
  static std::shared_ptr<const Pipeline> load(const std::filesystem::path& dir);
  // From parts already in memory (training, evaluation). The bank's captions are
  // embedded with `clip`.
  static std::shared_ptr<const Pipeline> from_parts(std::shared_ptr<const ClipModel> clip,
                                                    Tokenizer tokenizer, Tpn tpn, Tsm tsm,
                                                    PipelineConfig config,
                                                    std::vector<std::string> bank_captions);

  PlanResult plan(const PlanRequest& request) const;

  // Separate steps (the daemon's embed / retrieve routes).
  RowVec embed_image(const std::uint8_t* bytes, std::size_t size) const;  // (1, D), normalised
  RowVec embed_image(const RgbImage& image) const;
  Mat embed_images_preprocessed(const std::vector<float>& chw, int batch) const;
  Mat embed_texts(const std::vector<std::string>& texts) const;  // (N, D), normalised
  // Token rows for the text encoder ([sot, ..., eot], at most context_length).
  std::vector<std::vector<std::int32_t>> tokenize(const std::vector<std::string>& texts) const;
  // The longest token row the text encoder takes: the model's context, or less when it
  // was trained on shorter rows (config tokenizer.context_length).
  int text_context() const;
  // L2-normalised E_T of token rows as tokenize() makes them (N, D).
  Mat embed_token_rows(const std::vector<std::vector<std::int32_t>>& rows) const;
  TextBank build_bank(const std::vector<std::string>& captions) const;

  const TextBank& bank() const { return bank_; }
  // Whether load() took the bank's embeddings from bank.safetensors (no text encoding).
  bool bank_from_cache() const { return bank_from_cache_; }
  const PipelineConfig& config() const { return config_; }
  const ClipModel& clip() const { return *clip_; }
  const Tokenizer& tokenizer() const { return tokenizer_; }
  const Tpn& tpn() const { return tpn_; }
  const Tsm& tsm() const { return tsm_; }
  const nlohmann::json& card() const { return card_; }
  const std::filesystem::path& directory() const { return dir_; }
  PreprocessConfig preprocess_config() const;

 private:
  Pipeline() = default;
  // The parts checked and put together, the bank empty.
  static std::shared_ptr<Pipeline> assemble(std::shared_ptr<const ClipModel> clip, Tokenizer tokenizer, Tpn tpn,
                                            Tsm tsm, PipelineConfig config);
  std::shared_ptr<const ClipModel> clip_;
  Tokenizer tokenizer_{std::vector<BpeMerge>{}};
  Tpn tpn_;
  Tsm tsm_;
  PipelineConfig config_;
  TextBank bank_;
  bool bank_from_cache_ = false;
  nlohmann::json card_;
  std::filesystem::path dir_;
};

// config.json of a model version (the inverse of PipelineConfig + ClipConfig).
nlohmann::json pipeline_config_json(const ClipConfig& clip, const PipelineConfig& config);
PipelineConfig pipeline_config_from_json(const nlohmann::json& j);

// Writes a model version directory atomically: everything into `dir`.tmp-XXXX,
// each file fsynced, then renamed to `dir` (which must not exist).
struct ModelVersionFiles {
  ClipModel* clip = nullptr;
  Tpn* tpn = nullptr;
  Tsm* tsm = nullptr;
  PipelineConfig config;
  std::vector<BpeMerge> merges;
  nlohmann::json card;
  std::vector<std::string> bank_captions;
};
void write_model_version(const std::filesystem::path& dir, const ModelVersionFiles& files);
// Writes into the new directory `tmp` a child of the version in `parent` (a fine-tuned
// one): the parent's files copied (config, merges, bank seeds, ...), model.safetensors
// with the tensors of `replaced` in place of the parent's of the same names (the others,
// tpn.* and tsm.*, copied unchanged), card.json = `card`, and the bank cache made anew
// with the child's F_T; every file fsynced. The caller renames `tmp` into place (the
// daemon names versions and checks conflicts with its store).
void write_child_version(const std::filesystem::path& parent, const std::filesystem::path& tmp,
                         const ParamList& replaced, const nlohmann::json& card);
// Writes DIR/bank.safetensors: the embeddings of DIR/bank.jsonl with DIR's text encoder,
// so that loading the version encodes no text (write_model_version does it).
void write_bank_cache(const std::filesystem::path& dir);

}  // namespace olivia::model
