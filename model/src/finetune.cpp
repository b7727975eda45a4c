// Fine-tuning of F_I and F_T: Eq. 3 steps and epochs, the Eq. 4 update (LLU), retrieval
// evaluation and the LLU quality gate (finetune.hpp).
#include "olivia/model/finetune.hpp"

#include <algorithm>

#include "olivia/model/error.hpp"
#include "olivia/model/ops.hpp"

namespace olivia::model {

AdamWConfig FineTuneSettings::adamw() const {
  AdamWConfig c;
  c.lr = lr;
  c.weight_decay = weight_decay;
  return c;
}

ScClipLossConfig FineTuneSettings::sc_clip_loss() const {
  ScClipLossConfig c;
  c.pca_components = pca_components;
  c.label_smoothing = label_smoothing;
  return c;
}

CaptionedImages CaptionedImages::rows(const std::vector<int>& idx) const {
  CaptionedImages out;
  const std::size_t per = n ? images.size() / static_cast<std::size_t>(n) : 0;
  const bool shorts = !short_tokens.empty();
  for (int i : idx) {
    if (i < 0 || i >= n) throw ModelError(ErrorKind::kInvalidArgument, "CaptionedImages::rows: index out of range");
    const auto at = images.begin() + static_cast<std::ptrdiff_t>(per * static_cast<std::size_t>(i));
    out.images.insert(out.images.end(), at, at + static_cast<std::ptrdiff_t>(per));
    out.long_tokens.push_back(long_tokens[static_cast<std::size_t>(i)]);
    if (shorts) out.short_tokens.push_back(short_tokens[static_cast<std::size_t>(i)]);
    ++out.n;
  }
  return out;
}

namespace {

void check_batch(const CaptionedImages& b, int min_rows, bool need_short, const char* what) {
  if (b.n < min_rows)
    throw ModelError(ErrorKind::kInvalidArgument,
                     std::string(what) + ": a batch needs at least " + std::to_string(min_rows) + " pairs");
  if (static_cast<int>(b.long_tokens.size()) != b.n || (need_short && static_cast<int>(b.short_tokens.size()) != b.n))
    throw ModelError(ErrorKind::kInvalidArgument, std::string(what) + ": token rows do not match the images");
}

}  // namespace

// ---- Eq. 3 -----------------------------------------------------------------------

ScClipLossResult sc_clip_backward(ClipModel& clip, const CaptionedImages& batch, const FineTuneSettings& s) {
  check_batch(batch, 1, true, "sc_clip_backward");
  ImageEncoder::Cache ic;
  TextEncoder::Cache tl, ts;
  const Mat img = clip.visual.forward(batch.images, batch.n, &ic);  // (N, D)
  const Mat el = clip.text.forward(batch.long_tokens, &tl);         // (N, D)
  const Mat es = clip.text.forward(batch.short_tokens, &ts);        // (N, D)
  ScClipLossResult r = sc_clip_loss(img, el, es, clip.logit_scale.value(0, 0), s.sc_clip_loss());  // Eq. 3
  clip.visual.backward(r.d_image, ic);
  clip.text.backward(r.d_text_long, tl);
  clip.text.backward(r.d_text_short, ts);
  clip.logit_scale.grad(0, 0) += static_cast<float>(r.d_logit_scale);
  return r;
}

void clamp_logit_scale(ClipModel& clip, const FineTuneSettings& s) {
  clip.logit_scale.value(0, 0) = std::min(clip.logit_scale.value(0, 0), s.max_logit_scale);
}

double sc_clip_step(ClipModel& clip, AdamW& opt, const CaptionedImages& batch, const FineTuneSettings& s, float lr) {
  const ParamList ps = clip.parameters();
  zero_grads(ps);
  const double loss = sc_clip_backward(clip, batch, s).loss;
  clip_grad_norm(ps, s.max_grad_norm);
  opt.step(ps, lr);
  clamp_logit_scale(clip, s);
  return loss;
}

int sc_clip_epoch(ClipModel& clip, AdamW& opt, const CaptionedImages& set, const std::vector<int>& order, int batch,
                  const FineTuneSettings& s, const std::function<void(double)>& on_step) {
  const std::size_t bs = static_cast<std::size_t>(std::max(2, batch));
  int steps = 0;
  for (std::size_t lo = 0; lo < order.size(); lo += bs) {
    const std::vector<int> idx(order.begin() + static_cast<std::ptrdiff_t>(lo),
                               order.begin() + static_cast<std::ptrdiff_t>(std::min(order.size(), lo + bs)));
    if (idx.size() < 2) continue;
    const double loss = sc_clip_step(clip, opt, set.rows(idx), s);
    ++steps;
    if (on_step) on_step(loss);
  }
  return steps;
}

// ---- Eq. 4: the LLU --------------------------------------------------------------

LluAnchor make_llu_anchor(const ClipModel& clip, const CaptionedImages& batch, std::vector<float> extra_images,
                          int extra) {
  LluAnchor a;
  a.extra_images = std::move(extra_images);
  a.extra = extra;
  std::vector<float> all = batch.images;
  all.insert(all.end(), a.extra_images.begin(), a.extra_images.end());
  const int n = batch.n + extra;
  a.embeddings = n > 0 ? l2_normalize_forward(clip.visual.encode(all, n)) : Mat();
  return a;
}

LluResult llu_update(ClipModel& clip, const CaptionedImages& batch, const FineTuneSettings& s,
                     const std::function<void(int, double)>& on_step, const LluAnchor* anchor) {
  const bool anchored = anchor && s.anchor_weight > 0;
  if (anchored && anchor->embeddings.rows() != batch.n + anchor->extra)
    throw ModelError(ErrorKind::kInvalidArgument, "llu_update: the anchor is not of this batch");
  // Anchored, the batch's frames and the extra ones go through F_I together, once a step.
  std::vector<float> images;
  if (anchored) {
    images = batch.images;
    images.insert(images.end(), anchor->extra_images.begin(), anchor->extra_images.end());
  }
  const int n_images = anchored ? batch.n + anchor->extra : batch.n;
  check_batch(batch, 2, false, "llu_update");
  // mu is frozen (Eq. 4): AdamW skips it; restored however the loop ends.
  struct Freeze {
    Param& p;
    bool was;
    ~Freeze() { p.requires_grad = was; }
  } freeze{clip.logit_scale, clip.logit_scale.requires_grad};
  clip.logit_scale.requires_grad = false;
  const ParamList ps = clip.parameters();
  const float logit_scale = clip.logit_scale.value(0, 0);
  AdamW opt(s.adamw());
  LluResult res;
  for (int step = 1; step <= s.llu_steps; ++step) {
    zero_grads(ps);
    ImageEncoder::Cache ic;
    TextEncoder::Cache tc;
    const Mat img = clip.visual.forward(anchored ? images : batch.images, n_images, &ic);  // (N [+ N_e], D)
    const Mat txt = clip.text.forward(batch.long_tokens, &tc);                             // (N, D)
    const SitLossResult r = sit_loss(img.topRows(batch.n), txt, logit_scale, true);  // Eq. 4, mean over the batch
    if (anchored) {
      Mat d_img = anchor_loss(img, anchor->embeddings, s.anchor_weight).d_embedding;
      d_img.topRows(batch.n) += r.d_image;
      clip.visual.backward(d_img, ic);
    } else {
      clip.visual.backward(r.d_image, ic);
    }
    clip.text.backward(r.d_text, tc);
    clip_grad_norm(ps, s.max_grad_norm);
    opt.step(ps);
    if (step == 1) res.loss_first = r.loss;
    res.loss_last = r.loss;
    res.steps = step;
    if (on_step) on_step(step, r.loss);
  }
  return res;
}

RetrievalScore evaluate_retrieval(const ClipModel& clip, const CaptionedImages& set) {
  RetrievalScore r;
  if (set.n == 0) return r;
  const Mat img = clip.visual.encode(set.images, set.n);  // (N, D)
  const Mat txt = clip.text.encode(set.long_tokens);      // (N, D)
  r.loss = sit_loss(img, txt, clip.logit_scale.value(0, 0), true).loss;
  const Mat sims = l2_normalize_forward(img) * l2_normalize_forward(txt).transpose();  // (N, N)
  int hits = 0;
  for (int i = 0; i < set.n; ++i) {
    Eigen::Index best;
    sims.row(i).maxCoeff(&best);
    hits += best == i;
  }
  r.top1 = static_cast<double>(hits) / set.n;
  return r;
}

std::string LluGate::reason() const {
  if (passed()) return "";
  return batch_ok ? "probe retrieval dropped by " + std::to_string(probe_drop) : "batch retrieval did not improve";
}

LluGate llu_gate(const RetrievalScore& batch_before, const RetrievalScore& batch_after,
                 const RetrievalScore& probe_before, const RetrievalScore& probe_after, int probe_images,
                 const FineTuneSettings& s) {
  LluGate g;
  g.probe_drop = probe_before.top1 - probe_after.top1;
  g.batch_ok = batch_after.loss < batch_before.loss && batch_after.top1 >= batch_before.top1;
  g.probe_ok = probe_images == 0 || g.probe_drop <= s.max_probe_drop;
  return g;
}

}  // namespace olivia::model
