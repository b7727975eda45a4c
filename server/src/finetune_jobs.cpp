// What the fine-tuning jobs (job_llu_update.cpp, job_train.cpp) share besides the
// commit of their result (ModelService::commit_finetuned): the store's image-caption
// pairs loaded for the encoders, and a job's settings. The Eq. 3 and Eq. 4 steps, the
// retrieval evaluation and the LLU gate are model/finetune.hpp's, shared with
// `olivia train` and `olivia eval --table2`.
#include "finetune_jobs.hpp"

#include "olivia/model/pipeline.hpp"

namespace olivia::server {

PairSet load_pairs(const store::BlobStore& blobs, const ServingModel& m,
                   const std::vector<store::TrainingPair>& pairs) {
  PairSet s;
  std::vector<std::string> texts, shorts;
  for (const auto& p : pairs) {
    std::string bytes;
    try {
      bytes = blobs.get(p.sha256);
    } catch (const std::exception&) {
      continue;  // a deleted blob: skip the pair
    }
    auto chw = model::preprocess_image(reinterpret_cast<const std::uint8_t*>(bytes.data()),
                                       bytes.size(), m.pipeline->preprocess_config());
    s.pairs.images.insert(s.pairs.images.end(), chw.begin(), chw.end());
    texts.push_back(p.long_text);
    shorts.push_back(p.short_text.empty() ? p.long_text : p.short_text);
    s.image_ids.push_back(p.image_id);
    ++s.pairs.n;
  }
  s.pairs.long_tokens = m.pipeline->tokenize(texts);
  s.pairs.short_tokens = m.pipeline->tokenize(shorts);
  return s;
}

model::FineTuneSettings job_settings(const ServerConfig& config, const nlohmann::json& params) {
  model::FineTuneSettings s;
  s.lr = static_cast<float>(params.value("lr", config.llu_lr));
  s.llu_steps = params.value("steps", config.llu_steps);
  s.max_probe_drop = config.llu_probe_drop;
  s.anchor_weight = static_cast<float>(config.llu_anchor);
  return s;
}

}  // namespace olivia::server
