// The fine-tuning module (model/src/finetune.cpp): the Eq. 4 update (LLU) lowers its
// loss and leaves the temperature alone, weight decay is applied exactly as set, the
// Eq. 3 step clamps the logit scale after the optimiser step, epochs skip single-row
// minibatches, and the quality gate says why it refuses.
#include "olivia/model/finetune.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <random>
#include <stdexcept>

#include "olivia/model/error.hpp"
#include "olivia/model/ops.hpp"
#include "test_support.hpp"
#include "tiny_clip.hpp"

namespace om = olivia::model;
using om::Mat;

namespace {

om::ClipConfig tiny() { return olivia::test::tiny_clip_config(); }

// n pairs of random images (N, 3, 8, 8) and distinct captions [sot a b eot].
om::CaptionedImages pairs(int n, std::uint64_t seed) {
  om::CaptionedImages b;
  om::Rng rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  b.images.resize(static_cast<std::size_t>(n) * 3 * 8 * 8);
  for (auto& v : b.images) v = u(rng);
  for (int i = 0; i < n; ++i) {
    b.long_tokens.push_back({18, 1 + i % 17, 1 + (3 * i + 5) % 17, 19});
    b.short_tokens.push_back({18, 1 + (i + 7) % 17, 19});
  }
  b.n = n;
  return b;
}

Mat values_of(om::ClipModel& m, const std::string& name) { return om::find_param(m.parameters(), name)->value; }

}  // namespace

TEST(FineTuneSettings, DefaultsAreWhatTheDaemonShips) {
  const om::FineTuneSettings s;
  EXPECT_FLOAT_EQ(s.lr, 1e-5f);
  EXPECT_EQ(s.weight_decay, 0.0f);  // DECISIONS.md: a fine-tune does not pull its parent's weights to zero
  EXPECT_EQ(s.llu_steps, 30);
  EXPECT_EQ(s.max_grad_norm, 1.0);
  EXPECT_FLOAT_EQ(s.label_smoothing, 0.1f);
  EXPECT_EQ(s.pca_components, 32);
  EXPECT_FLOAT_EQ(s.max_logit_scale, std::log(100.0f));
  EXPECT_FLOAT_EQ(s.anchor_weight, 100.0f);  // chosen on validation seeds (BENCHMARKS.md "Table II")
  EXPECT_EQ(s.adamw().lr, s.lr);
  EXPECT_EQ(s.adamw().weight_decay, s.weight_decay);
  EXPECT_EQ(s.sc_clip_loss().pca_components, s.pca_components);
  EXPECT_EQ(s.sc_clip_loss().label_smoothing, s.label_smoothing);
}

TEST(CaptionedImages, RowsPicksImagesAndBothCaptionsInOrder) {
  const auto all = pairs(5, 1);
  const auto mb = all.rows({3, 0});
  ASSERT_EQ(mb.n, 2);
  const std::size_t per = 3 * 8 * 8;
  ASSERT_EQ(mb.images.size(), 2 * per);
  EXPECT_TRUE(std::equal(mb.images.begin(), mb.images.begin() + per, all.images.begin() + 3 * per));
  EXPECT_TRUE(std::equal(mb.images.begin() + per, mb.images.end(), all.images.begin()));
  EXPECT_EQ(mb.long_tokens[0], all.long_tokens[3]);
  EXPECT_EQ(mb.short_tokens[1], all.short_tokens[0]);
  EXPECT_THROW(all.rows({5}), om::ModelError);
}

TEST(LluUpdate, LowersTheEq4LossOnItsBatchAndKeepsTheTemperature) {
  auto clip = om::ClipModel::random(tiny(), 3);
  const auto batch = pairs(6, 2);
  const auto before = om::evaluate_retrieval(*clip, batch);
  const float mu = clip->logit_scale.value(0, 0);
  om::FineTuneSettings s;
  s.lr = 3e-3f;
  s.llu_steps = 8;
  int calls = 0;
  const auto r = om::llu_update(*clip, batch, s, [&](int step, double loss) {
    EXPECT_EQ(step, ++calls);
    EXPECT_TRUE(std::isfinite(loss));
  });
  EXPECT_EQ(calls, 8);
  EXPECT_EQ(r.steps, 8);
  EXPECT_NEAR(r.loss_first, before.loss, 1e-5);  // the loss before the first step is the batch's
  const auto after = om::evaluate_retrieval(*clip, batch);
  EXPECT_LT(after.loss, before.loss - 1e-3) << before.loss << " -> " << after.loss;
  EXPECT_EQ(clip->logit_scale.value(0, 0), mu);  // frozen (Eq. 4)
  EXPECT_TRUE(clip->logit_scale.requires_grad);  // and given back
}

// The anchor keeps the anchored frames' E_I nearer where they were than an update
// without it, and the update still lowers its loss (the text side and what of F_I the
// anchor leaves free do the work).
TEST(LluUpdate, TheAnchorHoldsTheAnchoredEmbeddings) {
  const auto batch = pairs(6, 2);
  const auto others = pairs(4, 9);
  std::vector<float> anchored = batch.images;
  anchored.insert(anchored.end(), others.images.begin(), others.images.end());
  auto drift = [&](float weight, double* loss_drop) {
    auto clip = om::ClipModel::random(tiny(), 3);
    const om::LluAnchor anchor = om::make_llu_anchor(*clip, batch, others.images, 4);
    EXPECT_EQ(anchor.embeddings.rows(), 10);
    om::FineTuneSettings s;
    s.lr = 3e-3f;
    s.llu_steps = 8;
    s.anchor_weight = weight;
    const auto before = om::evaluate_retrieval(*clip, batch);
    om::llu_update(*clip, batch, s, {}, &anchor);
    *loss_drop = before.loss - om::evaluate_retrieval(*clip, batch).loss;
    const Mat now = om::l2_normalize_forward(clip->visual.encode(anchored, 10));
    return (now - anchor.embeddings).rowwise().norm().mean();
  };
  double drop_free = 0, drop_held = 0;
  const double free = drift(0.0f, &drop_free), held = drift(100.0f, &drop_held);
  EXPECT_LT(held, 0.5 * free) << free << " vs " << held;
  EXPECT_GT(drop_held, 1e-3);
  // weight 0 or no anchor: the same update
  auto plain = om::ClipModel::random(tiny(), 3);
  om::FineTuneSettings s;
  s.lr = 3e-3f;
  s.llu_steps = 8;
  om::llu_update(*plain, batch, s);
  const Mat a = om::l2_normalize_forward(plain->visual.encode(anchored, 10));
  auto zero = om::ClipModel::random(tiny(), 3);
  const om::LluAnchor anchor = om::make_llu_anchor(*zero, batch, others.images, 4);
  s.anchor_weight = 0.0f;
  om::llu_update(*zero, batch, s, {}, &anchor);
  EXPECT_EQ((om::l2_normalize_forward(zero->visual.encode(anchored, 10)) - a).cwiseAbs().maxCoeff(), 0.0f);
}

TEST(LluUpdate, AStopFromTheCallbackEndsTheUpdateAndUnfreezesTheTemperature) {
  auto clip = om::ClipModel::random(tiny(), 4);
  om::FineTuneSettings s;
  s.llu_steps = 50;
  int calls = 0;
  EXPECT_THROW(om::llu_update(*clip, pairs(3, 5), s,
                              [&](int step, double) {
                                ++calls;
                                if (step == 2) throw std::runtime_error("cancelled");
                              }),
               std::runtime_error);
  EXPECT_EQ(calls, 2);
  EXPECT_TRUE(clip->logit_scale.requires_grad);
  EXPECT_THROW(om::llu_update(*clip, pairs(1, 5), s), om::ModelError);  // Eq. 4 needs negatives
}

// Decoupled decay (torch.optim.AdamW): the same step with and without decay differ by
// exactly lr * wd * (the value before the step), on every trainable tensor.
TEST(LluUpdate, WeightDecayIsAppliedExactlyAsSet) {
  const auto batch = pairs(4, 6);
  auto plain = om::ClipModel::random(tiny(), 7);
  auto decayed = std::make_unique<om::ClipModel>(*plain);
  const Mat w0 = values_of(*plain, "visual.proj");
  om::FineTuneSettings s;
  s.lr = 1e-2f;
  s.llu_steps = 1;
  om::llu_update(*plain, batch, s);
  s.weight_decay = 0.5f;
  om::llu_update(*decayed, batch, s);
  const Mat diff = values_of(*plain, "visual.proj") - values_of(*decayed, "visual.proj");
  const Mat expect = (s.lr * s.weight_decay) * w0;
  EXPECT_GT(expect.cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_LT((diff - expect).cwiseAbs().maxCoeff(), 1e-6);
  // The shipped default has none: two default updates from one start are identical to
  // one with weight_decay 0 spelled out.
  auto a = om::ClipModel::random(tiny(), 8);
  auto b = std::make_unique<om::ClipModel>(*a);
  om::FineTuneSettings d;
  d.lr = 1e-2f;
  d.llu_steps = 2;
  om::llu_update(*a, batch, d);
  d.weight_decay = 0.0f;
  om::llu_update(*b, batch, d);
  EXPECT_EQ(values_of(*a, "visual.proj"), values_of(*b, "visual.proj"));
}

// The clamp comes after the optimiser step: from a scale above ln 100 one step ends
// exactly at ln 100. With the clamp before the step, as `olivia train` once had it, the
// step would move the clamped value by about lr (Adam's first step is lr * sign(grad)),
// up or down, and end at ln 100 +- lr.
TEST(ScClipStep, ClampsTheLogitScaleAfterTheStep) {
  const om::FineTuneSettings s;
  const auto batch = pairs(4, 9);
  auto clip = om::ClipModel::random(tiny(), 10);
  clip->logit_scale.value(0, 0) = s.max_logit_scale + 1.0f;  // above the bound before the step
  om::zero_grads(clip->parameters());
  om::sc_clip_backward(*clip, batch, s);
  ASSERT_GT(std::abs(clip->logit_scale.grad(0, 0)), 1e-6f);  // the step does move the scale
  om::AdamW opt(s.adamw());
  const double loss = om::sc_clip_step(*clip, opt, batch, s, 0.05f);
  EXPECT_TRUE(std::isfinite(loss));
  EXPECT_EQ(clip->logit_scale.value(0, 0), s.max_logit_scale);
}

TEST(ScClipStep, TheStepLowersTheEq3LossOnItsMinibatch) {
  auto clip = om::ClipModel::random(tiny(), 11);
  const auto batch = pairs(5, 12);
  om::FineTuneSettings s;
  s.lr = 3e-3f;
  om::AdamW opt(s.adamw());
  const double first = om::sc_clip_step(*clip, opt, batch, s);
  double last = first;
  for (int i = 0; i < 6; ++i) last = om::sc_clip_step(*clip, opt, batch, s);
  EXPECT_LT(last, first - 1e-3) << first << " -> " << last;
}

TEST(ScClipEpoch, CutsTheOrderIntoMinibatchesAndSkipsASingleRow) {
  auto clip = om::ClipModel::random(tiny(), 13);
  const auto set = pairs(5, 14);
  om::FineTuneSettings s;
  om::AdamW opt(s.adamw());
  int seen = 0;
  const int steps = om::sc_clip_epoch(*clip, opt, set, {4, 2, 0, 1, 3}, 2, s, [&](double) { ++seen; });
  EXPECT_EQ(steps, 2);  // {4, 2}, {0, 1}; {3} alone has no negatives
  EXPECT_EQ(seen, 2);
  EXPECT_EQ(opt.steps(), 2);
}

TEST(LluGate, PassesOnlyALowerBatchLossWithoutARetrievalLoss) {
  om::FineTuneSettings s;
  s.max_probe_drop = 0.05;
  const om::RetrievalScore b0{0.5, 2.0}, better{0.5, 1.5}, same_loss{1.0, 2.0}, worse_top1{0.25, 1.0};
  EXPECT_TRUE(om::llu_gate(b0, better, {}, {}, 0, s).passed());
  EXPECT_EQ(om::llu_gate(b0, better, {}, {}, 0, s).reason(), "");
  EXPECT_FALSE(om::llu_gate(b0, same_loss, {}, {}, 0, s).passed());
  EXPECT_EQ(om::llu_gate(b0, worse_top1, {}, {}, 0, s).reason(), "batch retrieval did not improve");
  // Probe: a drop past max_probe_drop refuses; an empty probe set cannot.
  const om::RetrievalScore p0{0.8, 1.0}, p_small{0.76, 1.0}, p_big{0.7, 1.0};
  EXPECT_TRUE(om::llu_gate(b0, better, p0, p_small, 10, s).passed());
  const auto g = om::llu_gate(b0, better, p0, p_big, 10, s);
  EXPECT_FALSE(g.passed());
  EXPECT_NEAR(g.probe_drop, 0.1, 1e-12);
  EXPECT_NE(g.reason().find("probe retrieval dropped by"), std::string::npos);
  EXPECT_TRUE(om::llu_gate(b0, better, p0, p_big, 0, s).passed());
}
