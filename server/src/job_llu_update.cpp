// The llu_update job (paper IV-A.2): Eq. 4 on the buffer batch |B| (SC-CLIP's F_I and
// F_T fine-tuned on the newly captioned images), the quality gate on the batch and on a
// held-out probe of earlier images, then the commit (ModelService::commit_finetuned): a new
// version, D_T rebuilt, the hot swap.
#include <algorithm>
#include <random>

#include "finetune_jobs.hpp"
#include "olivia/model/pipeline.hpp"
#include "olivia/server/job_service.hpp"

namespace olivia::server {

nlohmann::json JobService::run_llu_update(JobContext& ctx) {
  const ModelService::FinetuneStart from = models_.begin_finetune();
  const auto& parent = from.parent;
  const auto& params = ctx.job().params;
  std::vector<store::TrainingPair> batch_pairs;
  std::vector<store::TrainingPair> probe_pairs;
  db_.read([&](store::Reader& c) {
    if (params.contains("image_ids") && params["image_ids"].is_array()) {
      std::vector<std::int64_t> ids;
      for (const auto& v : params["image_ids"]) {
        if (v.is_number_integer()) ids.push_back(v.get<std::int64_t>());
      }
      batch_pairs = store::training_pairs_for(c, ids);
    } else {
      batch_pairs = store::captioned_batch(c, config_.llu_batch);
    }
    // The held-out probe set: images trained on by earlier updates (what the model
    // should not forget), up to 64, picked by a seeded shuffle.
    probe_pairs = store::training_pairs_with_status(c, {store::ImageStatus::kTrained});
  });
  std::mt19937_64 rng(static_cast<std::uint64_t>(ctx.job().id));
  std::shuffle(probe_pairs.begin(), probe_pairs.end(), rng);
  if (probe_pairs.size() > 64) probe_pairs.resize(64);
  if (batch_pairs.size() < 2)
    throw Error(ErrorKind::kConflict, "llu_update needs at least 2 captioned images");
  ctx.step(0.02, 0);

  auto clip = std::make_shared<model::ClipModel>(parent->pipeline->clip());  // a private, trainable copy of F_I and F_T
  const PairSet batch = load_pairs(blobs_, *parent, batch_pairs);
  const PairSet probe = load_pairs(blobs_, *parent, probe_pairs);
  if (batch.n() < 2)
    throw Error(ErrorKind::kConflict, "llu_update: fewer than 2 batch images are readable");
  const model::RetrievalScore before_batch = model::evaluate_retrieval(*clip, batch.pairs);
  const model::RetrievalScore before_probe = model::evaluate_retrieval(*clip, probe.pairs);
  ctx.step(0.05, 0);

  // Eq. 4, the same update `olivia eval --table2` measures (model/finetune.hpp).
  const model::FineTuneSettings settings = job_settings(config_, params);
  const int steps = settings.llu_steps;
  double loss = 0;
  nlohmann::json loss_curve = nlohmann::json::array();  // [step, loss] of every step: the console's chart
  // The anchor: the batch's and the probe's frames, their E_I kept where the parent put
  // them (the frozen TPN reads E_I; model/finetune.hpp).
  const model::LluAnchor anchor = model::make_llu_anchor(*clip, batch.pairs, probe.pairs.images, probe.n());
  model::llu_update(
      *clip, batch.pairs, settings,
      [&](int step, double step_loss) {
        loss = step_loss;
        loss_curve.push_back({step, step_loss});
        ctx.step(0.05 + 0.75 * step / steps, step, loss);
      },
      &anchor);
  const model::RetrievalScore after_batch = model::evaluate_retrieval(*clip, batch.pairs);
  const model::RetrievalScore after_probe = model::evaluate_retrieval(*clip, probe.pairs);
  const model::LluGate gate =
      model::llu_gate(before_batch, after_batch, before_probe, after_probe, probe.n(), settings);
  nlohmann::json metrics = {{"parent", parent->version},
                            {"batch",
                             {{"images", batch.n()},
                              {"top1_before", before_batch.top1},
                              {"top1_after", after_batch.top1},
                              {"loss_before", before_batch.loss},
                              {"loss_after", after_batch.loss}}},
                            {"probe",
                             {{"images", probe.n()},
                              {"top1_before", before_probe.top1},
                              {"top1_after", after_probe.top1},
                              {"max_drop", settings.max_probe_drop}}},
                            {"steps", steps},
                            {"loss_curve", loss_curve},
                            {"lr", settings.lr},
                            {"anchor_weight", settings.anchor_weight},
                            {"gate_passed", gate.passed()}};
  if (!gate.passed()) {
    throw Error(ErrorKind::kConflict, "quality gate rejected the update: " + gate.reason() +
                                          "; metrics " + metrics.dump());
  }
  ctx.step(0.82, steps, loss);

  models_.commit_finetuned(ctx.job().id, [&] { ctx.check(); }, from, *clip, metrics, batch.image_ids, "llu_update");
  return metrics;
}

}  // namespace olivia::server
