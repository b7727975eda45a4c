// Fine-tuning of the SC-CLIP encoders F_I and F_T: the one home of the two updates the
// paper trains them with.
//   Eq. 3 (SC-CLIP distillation): long and short captions, PCE on the image features
//         for the short term, learnt temperature; sc_clip_backward / sc_clip_step /
//         sc_clip_epoch.
//   Eq. 4 (the lifelong-learning update, LLU): the image -> text SIT loss on the
//         buffer batch, temperature frozen, full-batch steps; llu_update, with the
//         retrieval evaluation and the quality gate the daemon applies before it
//         ships an update.
// The daemon's `llu_update` and `train` jobs (server/src/job_llu_update.cpp, job_train.cpp), `olivia train`
// stage 1 (client/cli/train_stages.cpp) and `olivia eval --table2`
// (client/cli/cmd_tables.cpp) all call these functions with one FineTuneSettings, so
// Table II's LLU row measures the update the daemon ships (DECISIONS.md, "One
// fine-tuning module").
// Shapes: N rows (images / captions) of a batch, R the image side, D the embedding width.
#pragma once

#include <cmath>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "olivia/model/clip.hpp"
#include "olivia/model/losses.hpp"
#include "olivia/model/optim.hpp"

namespace olivia::model {

// Every setting of a fine-tune, defaults = what the daemon ships (its --llu-lr,
// --llu-steps and --llu-probe-drop defaults; tests/server/llu_test.cpp checks
// that the two agree). A caller overrides only what it is asked to (a flag, a job's
// params); everything else is the struct's.
struct FineTuneSettings {
  float lr = 1e-5f;               // AdamW step size, per optimiser step
  float weight_decay = 0.0f;      // AdamW decoupled decay, per step p -= lr * wd * p (0: none)
  double max_grad_norm = 1.0;     // the global L2 norm of all grads is clipped to this before each step
  int llu_steps = 30;             // Eq. 4: full-batch optimiser steps of one LLU (i_t of the paper)
  float label_smoothing = 0.1f;   // Eq. 3: CE label smoothing (Long-CLIP's 0.1); Eq. 4 has none
  int pca_components = 32;        // Eq. 3: k of PCE; identity on a minibatch of <= k + 1 rows
  float max_logit_scale = std::log(100.0f);  // Eq. 3: logit_scale (log 1/temperature) clamped to
                                             // at most ln 100 after every optimiser step (CLIP)
  double max_probe_drop = 0.05;   // LLU gate: largest allowed drop of the probe set's top-1 (0..1)
  float anchor_weight = 100.0f;   // LLU: weight of the anchor term (anchor_loss; 0: none); chosen
                                  // on validation seeds (BENCHMARKS.md "Table II")

  AdamWConfig adamw() const;           // {lr, 0.9, 0.999, 1e-8, weight_decay}
  ScClipLossConfig sc_clip_loss() const;  // {pca_components, label_smoothing}
};

// Image-caption pairs ready for the encoders.
struct CaptionedImages {
  std::vector<float> images;                            // (N, 3, R, R), preprocess_image's layout
  std::vector<std::vector<std::int32_t>> long_tokens;   // T_l: N token rows
  std::vector<std::vector<std::int32_t>> short_tokens;  // T_s: N token rows (Eq. 3 only)
  int n = 0;                                            // N
  // Rows `idx` (a minibatch), in that order; short_tokens only when this set has them.
  CaptionedImages rows(const std::vector<int>& idx) const;
};

// ---- Eq. 3 -----------------------------------------------------------------------

// Forward and backward of Eq. 3 on one minibatch (N >= 1; one pair has loss 0;
// short_tokens present):
// accumulates into the grads of F_I, F_T and logit_scale; zeroing is the caller's.
ScClipLossResult sc_clip_backward(ClipModel& clip, const CaptionedImages& batch, const FineTuneSettings& s);

// After an optimiser step: logit_scale clamped to s.max_logit_scale.
void clamp_logit_scale(ClipModel& clip, const FineTuneSettings& s);

// One Eq. 3 optimiser step: grads zeroed, sc_clip_backward, the grad norm clipped,
// opt.step at `lr` (< 0: the optimiser's own), logit_scale clamped. Returns the
// minibatch loss (before the step).
double sc_clip_step(ClipModel& clip, AdamW& opt, const CaptionedImages& batch, const FineTuneSettings& s,
                    float lr = -1.0f);

// One Eq. 3 epoch: `order` (indices into `set`) cut into minibatches of `batch` rows,
// one sc_clip_step each; a last minibatch of fewer than 2 rows is skipped. on_step(loss)
// runs after every step and may throw to stop. Returns the steps taken.
int sc_clip_epoch(ClipModel& clip, AdamW& opt, const CaptionedImages& set, const std::vector<int>& order,
                  int batch, const FineTuneSettings& s, const std::function<void(double loss)>& on_step = {});

// ---- Eq. 4: the LLU --------------------------------------------------------------

struct LluResult {
  int steps = 0;
  double loss_first = 0;  // mean Eq. 4 loss before the first step
  double loss_last = 0;   // ... before the last step
};

// One LLU: s.llu_steps full-batch AdamW steps (s.adamw()) of the mean SIT loss (Eq. 4)
// on F_I and F_T over `batch` (N >= 2), logit_scale frozen (its requires_grad is
// restored afterwards). on_step(step, loss) runs after every step (1-based) and may
// throw to stop.
// With `anchor` and s.anchor_weight > 0, each step also pulls the normalised E_I of the
// anchor's images back towards where the encoder put them before the update
// (anchor_loss): the TPN, frozen, reads E_I, so the update is kept from moving its
// input while F_T (and what of F_I the anchor leaves free) align the new captions.
struct LluAnchor {
  std::vector<float> extra_images;  // frames anchored besides the batch's own (N_e, 3, R, R)
  int extra = 0;                    // N_e
  Mat embeddings;                   // (N_batch + N_e, D), normalised, the batch's rows first:
                                    // the encoder's before the update
};
// The anchor of `batch`'s frames and `extra` more, as `clip` embeds them now. The batch's
// frames go through the encoder once a step for both terms.
LluAnchor make_llu_anchor(const ClipModel& clip, const CaptionedImages& batch, std::vector<float> extra_images,
                          int extra);
LluResult llu_update(ClipModel& clip, const CaptionedImages& batch, const FineTuneSettings& s,
                     const std::function<void(int step, double loss)>& on_step = {},
                     const LluAnchor* anchor = nullptr);

// Top-1 image -> text retrieval among the set's own long captions, and the mean Eq. 4
// loss; forward only. Both 0 on an empty set.
struct RetrievalScore {
  double top1 = 0;
  double loss = 0;
};
RetrievalScore evaluate_retrieval(const ClipModel& clip, const CaptionedImages& set);

// The quality gate an LLU must pass before it ships: on its batch the Eq. 4 loss lower
// and top-1 not worse; on the probe set (images earlier updates trained on, may be
// empty) top-1 not more than s.max_probe_drop lower.
struct LluGate {
  bool batch_ok = false;
  bool probe_ok = false;
  double probe_drop = 0;  // probe top-1 before - after
  bool passed() const { return batch_ok && probe_ok; }
  std::string reason() const;  // why it failed ("" when passed)
};
LluGate llu_gate(const RetrievalScore& batch_before, const RetrievalScore& batch_after,
                 const RetrievalScore& probe_before, const RetrievalScore& probe_after, int probe_images,
                 const FineTuneSettings& s);

}  // namespace olivia::model
