// What the fine-tuning jobs (job_llu_update.cpp, job_train.cpp) share besides the
// commit of their result (ModelService::commit_finetuned): the store's image-caption pairs loaded
// for the encoders, and a job's fine-tuning settings.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <vector>

#include "olivia/model/finetune.hpp"
#include "olivia/server/config.hpp"
#include "olivia/server/engine.hpp"
#include "olivia/store/blobs.hpp"
#include "olivia/store/captions.hpp"

namespace olivia::server {

// Image-caption pairs of the store, ready for the encoders, with their image ids.
struct PairSet {
  model::CaptionedImages pairs;         // images (N, 3, R, R), T_l, T_s
  std::vector<std::int64_t> image_ids;  // N
  int n() const { return pairs.n; }
};

// The pairs whose blobs can be read (a deleted blob drops its pair), preprocessed and
// tokenised as the serving model `m` does.
PairSet load_pairs(const store::BlobStore& blobs, const ServingModel& m,
                   const std::vector<store::TrainingPair>& pairs);

// The fine-tuning settings of a job: the shared defaults (model/finetune.hpp), with the
// daemon's --llu-lr, --llu-steps and --llu-probe-drop, and a job's own "lr" / "steps".
model::FineTuneSettings job_settings(const ServerConfig& config, const nlohmann::json& params);

}  // namespace olivia::server
