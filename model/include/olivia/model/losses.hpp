// SC-CLIP losses. Inputs are the encoders' raw outputs (not normalised); the
// losses normalise them and return gradients w.r.t. the raw outputs.
#pragma once

#include "olivia/model/tensor.hpp"

namespace olivia::model {

// PCE (Long-CLIP's principal component extraction) of features X (N, D):
// centre by the batch mean m, basis P (D, k) = the top-k right singular vectors
// of X - m, reconstruct Y = (X - m) P P^T + m. Identity when N <= k + 1.
struct PceCache {
  Mat basis;      // (D, k); empty when identity
  bool identity = true;
};
Mat pce_forward(const Mat& x, int components, PceCache* cache);
// Gradient with the basis held fixed (stop-gradient on P, as torch.no_grad on
// the basis in the reference); the mean is differentiated.
Mat pce_backward(const Mat& dy, const PceCache& cache);

struct ScClipLossConfig {
  int pca_components = 32;
  float label_smoothing = 0.0f;  // Long-CLIP uses 0.1
};

struct ScClipLossResult {
  double loss = 0.0;         // L_long + L_short
  double loss_long = 0.0;    // symmetric CE of s * I T_l^T
  double loss_short = 0.0;   // symmetric CE of s * PCE(I) T_s^T
  Mat d_image, d_text_long, d_text_short;  // same shapes as the inputs
  double d_logit_scale = 0.0;
};

// Eq. 3 in Long-CLIP's symmetric form, s = exp(logit_scale):
//   I = norm(image), Tl = norm(text_long), Ts = norm(text_short), Is = norm(PCE(I))
//   L = [CE(s I Tl^T) + CE(s Tl I^T)] / 2 + [CE(s Is Ts^T) + CE(s Ts Is^T)] / 2
// labels = arange(N). image, text_long, text_short (N, D).
ScClipLossResult sc_clip_loss(const Mat& image, const Mat& text_long, const Mat& text_short,
                              float logit_scale, const ScClipLossConfig& config = {});

struct SitLossResult {
  double loss = 0.0;
  Mat d_image, d_text;
};
// Eq. 4 (LLU): L = - sum_i log softmax_j(cos(E_I_i, E_T_j) / mu)_i, image -> text
// only, negatives = the texts of this batch; mu = 1 / exp(logit_scale), frozen (no
// gradient to the temperature). mean = true divides by N (Eq. 4 sums).
SitLossResult sit_loss(const Mat& image, const Mat& text, float logit_scale, bool mean = false);

// The LLU anchor: L = weight / N * sum_i || E_i / |E_i| - A_i ||^2, the squared distance
// of each normalised embedding (N, D) from its anchor (N, D, normalised: where the
// parent's encoder put it); d_embedding is dL/dE.
struct AnchorLossResult {
  double loss = 0.0;
  Mat d_embedding;
};
AnchorLossResult anchor_loss(const Mat& embedding, const Mat& anchor, float weight);

}  // namespace olivia::model
