// The three training stages of `olivia train` (paper VI): SC-CLIP (Eq. 3), TPN
// (WTA, Eq. 2) and TSM (CE on k*, Eq. 7), each with AdamW, a cosine schedule with
// linear warm-up, early stopping on the validation loss, a progress bar and a
// per-epoch checkpoint in <work>/checkpoints/ that --resume continues from.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "olivia/model/clip.hpp"
#include "olivia/model/pipeline.hpp"
#include "olivia/model/tokenizer.hpp"
#include "train_data.hpp"

namespace olivia::cli {

struct StageOptions {
  int epochs = 10;
  int batch = 32;
  float lr = 1e-3f;
  float weight_decay = 1e-4f;
  int patience = 5;
  double minutes = 0;  // stop after the epoch that passes this wall time (0: no limit)
  float warmup_fraction = 0.05f;
  float clearance_weight = 0;  // TPN only: the clearance loss beside WTA (model/clearance.hpp); 0 = off
};

struct StageContext {
  std::filesystem::path checkpoints;  // directory
  bool resume = false;
  unsigned long long seed = 0;
};

// Each returns the stage's metrics (validation losses etc.) and leaves the best
// validation weights in the model.
nlohmann::json train_sc_clip(model::ClipModel& clip, const model::Tokenizer& tok, const TrainData& data,
                             const StageOptions& o, const StageContext& ctx, int max_tokens = 248);
// E_I of every sample with the (frozen) SCIE, L2-normalised: (N, D).
model::Mat embed_all_images(const model::ClipModel& clip, const TrainData& data);
model::Mat embed_all_texts(const model::ClipModel& clip, const model::Tokenizer& tok,
                           const std::vector<std::string>& texts, int max_tokens = 248);
nlohmann::json train_tpn(model::Tpn& tpn, const model::Mat& image_emb, const TrainData& data,
                         const model::TpnInputMask& mask, const StageOptions& o, const StageContext& ctx);
// Builds D_TSM from the TPN's predictions (k* per sample, model/tsm.hpp) and trains the TSM.
nlohmann::json train_tsm(model::Tsm& tsm, const model::Tpn& tpn, const model::Mat& image_emb,
                         const model::Mat& text_emb, TrainData& data, const model::InputMask& mask,
                         const StageOptions& o, const StageContext& ctx);

// Token rows [sot ... eot] of at most context_length tokens.
std::vector<std::vector<std::int32_t>> token_rows(const model::Tokenizer& tok,
                                                  const std::vector<std::string>& texts, int context);

}  // namespace olivia::cli
