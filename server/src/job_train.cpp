// The train job: SC-CLIP re-distilled with Eq. 3 (long and short captions, paper VI stage 1)
// on every image that has an accepted caption, in shuffled minibatches for `epochs`
// passes. A seeded tenth of the images (at least 2) is held out; the gate wants the
// held-out Eq. 4 loss lower and its top-1 retrieval not worse than --llu-probe-drop.
#include <algorithm>
#include <numeric>
#include <random>

#include "finetune_jobs.hpp"
#include "olivia/model/pipeline.hpp"
#include "olivia/model/optim.hpp"
#include "olivia/server/job_service.hpp"

namespace olivia::server {

nlohmann::json JobService::run_train(JobContext& ctx) {
  const ModelService::FinetuneStart from = models_.begin_finetune();
  const auto& parent = from.parent;
  const auto& params = ctx.job().params;
  std::vector<store::TrainingPair> pairs;
  pairs = db_.read([](store::Reader& r) {
    return store::training_pairs_with_status(
        r, {store::ImageStatus::kCaptioned, store::ImageStatus::kTrained});
  });
  const int max_images = params.value("max_images", 4096);
  std::mt19937_64 rng(static_cast<std::uint64_t>(params.value("seed", ctx.job().id)));
  std::shuffle(pairs.begin(), pairs.end(), rng);
  if (static_cast<int>(pairs.size()) > max_images)
    pairs.resize(static_cast<std::size_t>(max_images));
  if (pairs.size() < 6)
    throw Error(ErrorKind::kConflict, "train needs at least 6 images with accepted captions");
  const std::size_t held = std::max<std::size_t>(2, pairs.size() / 10);
  const std::vector<store::TrainingPair> held_pairs(
      pairs.begin(), pairs.begin() + static_cast<std::ptrdiff_t>(held));
  const std::vector<store::TrainingPair> train_pairs(
      pairs.begin() + static_cast<std::ptrdiff_t>(held), pairs.end());
  ctx.step(0.02, 0);
  auto clip = std::make_shared<model::ClipModel>(parent->pipeline->clip());  // a private, trainable copy
  const PairSet train = load_pairs(blobs_, *parent, train_pairs);
  const PairSet probe = load_pairs(blobs_, *parent, held_pairs);
  if (train.n() < 2 || probe.n() < 2)
    throw Error(ErrorKind::kConflict, "train: too few readable images");
  const model::RetrievalScore before = model::evaluate_retrieval(*clip, probe.pairs);
  ctx.step(0.05, 0);

  // Eq. 3 in shuffled minibatches, with the daemon's fine-tuning settings (model/finetune.hpp).
  const int epochs = params.value("epochs", 2);
  const int bs = std::max(2, params.value("batch", 32));
  const model::FineTuneSettings settings = job_settings(config_, params);
  model::AdamW opt(settings.adamw());
  std::vector<int> order(static_cast<std::size_t>(train.n()));
  std::iota(order.begin(), order.end(), 0);
  const int per_epoch = (train.n() + bs - 1) / bs;
  const std::int64_t total = static_cast<std::int64_t>(per_epoch) * epochs;
  std::int64_t step = 0;
  double loss = 0;
  nlohmann::json loss_curve = nlohmann::json::array();  // [step, minibatch loss]: the console's chart
  for (int e = 0; e < epochs; ++e) {
    std::shuffle(order.begin(), order.end(), rng);
    model::sc_clip_epoch(*clip, opt, train.pairs, order, bs, settings, [&](double step_loss) {
      loss = step_loss;
      ++step;
      loss_curve.push_back({step, step_loss});
      ctx.step(0.05 + 0.75 * static_cast<double>(step) / static_cast<double>(total), step, loss);
    });
  }
  const model::RetrievalScore after = model::evaluate_retrieval(*clip, probe.pairs);
  const bool ok = after.loss < before.loss && before.top1 - after.top1 <= settings.max_probe_drop;
  nlohmann::json metrics = {{"parent", parent->version},
                            {"train",
                             {{"images", train.n()},
                              {"epochs", epochs},
                              {"batch", bs},
                              {"steps", step},
                              {"loss_last", loss}}},
                            {"loss_curve", loss_curve},
                            {"held_out",
                             {{"images", probe.n()},
                              {"top1_before", before.top1},
                              {"top1_after", after.top1},
                              {"loss_before", before.loss},
                              {"loss_after", after.loss},
                              {"max_drop", settings.max_probe_drop}}},
                            {"lr", settings.lr},
                            {"gate_passed", ok}};
  if (!ok) {
    throw Error(ErrorKind::kConflict,
                "quality gate rejected the training: held-out retrieval did not improve; "
                "metrics " +
                    metrics.dump());
  }
  ctx.step(0.82, step, loss);
  models_.commit_finetuned(ctx.job().id, [&] { ctx.check(); }, from, *clip, metrics, train.image_ids, "train");
  return metrics;
}

}  // namespace olivia::server
