// Stateless ops, forward and backward side by side (llm.c style). A forward
// returns its output; what the backward needs is either an argument the caller
// already holds (the input, the output) or a small cache struct filled by the
// forward. Backward functions ACCUMULATE (+=) into parameter gradients and
// RETURN the gradient w.r.t. the input. Shapes use the legend of model/README.md:
//   N rows (tokens or samples), C channels, K classes.
#pragma once

#include <cstdint>
#include <vector>

#include "olivia/model/tensor.hpp"

namespace olivia::model {

// ---- linear: y = x W^T + b ------------------------------------------------
// x (N, in), W (out, in), b (1, out) or nullptr -> y (N, out)
Mat linear_forward(const Mat& x, const Mat& W, const Mat* b);
// dy (N, out). Accumulates dW += dy^T x (if dW), db += sum_rows dy (if db).
// Returns dx = dy W when want_dx, else an empty matrix.
Mat linear_backward(const Mat& dy, const Mat& x, const Mat& W, Mat* dW, Mat* db,
                    bool want_dx = true);

// ---- layer norm over the last dim -----------------------------------------
struct LayerNormCache {
  Mat xhat;     // (N, C) normalised input
  RowVec rstd;  // (1, N) 1/sqrt(var + eps)
};
// x (N, C), gamma/beta (1, C) -> (N, C). cache may be nullptr (inference).
Mat layer_norm_forward(const Mat& x, const Mat& gamma, const Mat& beta, float eps,
                       LayerNormCache* cache);
Mat layer_norm_backward(const Mat& dy, const LayerNormCache& cache, const Mat& gamma,
                        Mat* dgamma, Mat* dbeta);

// ---- activations (elementwise; backward takes the forward INPUT x) --------
Mat quick_gelu_forward(const Mat& x);  // x * sigmoid(1.702 x), as CLIP
Mat quick_gelu_backward(const Mat& dy, const Mat& x);
Mat gelu_forward(const Mat& x);  // exact (erf) GELU, as torch.nn.GELU()
Mat gelu_backward(const Mat& dy, const Mat& x);
Mat relu_forward(const Mat& x);
Mat relu_backward(const Mat& dy, const Mat& x);
Mat sigmoid_forward(const Mat& x);
Mat tanh_forward(const Mat& x);

// ---- softmax over each row (backward takes the forward OUTPUT y) ----------
Mat softmax_rows_forward(const Mat& x);
Mat softmax_rows_backward(const Mat& dy, const Mat& y);
void softmax_rows_inplace(Mat& x);

// ---- L2 normalisation of each row ------------------------------------------
// x (N, C) -> x / max(||x||, eps). norms (1, N) filled when non-null.
Mat l2_normalize_forward(const Mat& x, RowVec* norms = nullptr, float eps = 1e-12f);
// y = forward output, norms = the norms the forward saw.
Mat l2_normalize_backward(const Mat& dy, const Mat& y, const RowVec& norms);

// ---- cross-entropy with label smoothing ------------------------------------
// logits (N, K), targets N ints in [0, K). Target distribution
// (1 - eps) onehot + eps / K, as torch.nn.functional.cross_entropy(label_smoothing=eps).
// Returns the mean loss over rows; dlogits (N, K) = d(mean loss)/dlogits when non-null.
double cross_entropy_forward_backward(const Mat& logits, const std::vector<int>& targets,
                                      float label_smoothing, Mat* dlogits);

// ---- embedding lookup ------------------------------------------------------
// table (V, C), ids N -> (N, C). Throws ModelError on an id out of range.
Mat embedding_forward(const Mat& table, const std::vector<int32_t>& ids);
// dtable += scatter-add of dy (N, C) rows into ids.
void embedding_backward(const Mat& dy, const std::vector<int32_t>& ids, Mat& dtable);

// ---- conv2d (channels-last) ------------------------------------------------
// Input x (B*H*W, Cin): row (b*H + y)*W + x, one column per channel.
// Weight (Cout, Cin*kh*kw) in PyTorch order (c, ky, kx). Output (B*Ho*Wo, Cout).
// Zero padding, square kernel. Patch embedding: kernel = stride = patch, pad 0.
struct Conv2dShape {
  int batch = 1, in_channels = 0, height = 0, width = 0;
  int out_channels = 0, kernel = 1, stride = 1, padding = 0;
  int out_height() const { return (height + 2 * padding - kernel) / stride + 1; }
  int out_width() const { return (width + 2 * padding - kernel) / stride + 1; }
};
// im2col: (B*Ho*Wo, Cin*k*k).
Mat im2col(const Mat& x, const Conv2dShape& s);
// Adds the column gradient back into an input-shaped gradient (B*H*W, Cin).
Mat col2im(const Mat& dcols, const Conv2dShape& s);
Mat conv2d_forward(const Mat& x, const Mat& W, const Mat* b, const Conv2dShape& s);
Mat conv2d_backward(const Mat& dy, const Mat& x, const Mat& W, Mat* dW, Mat* db,
                    const Conv2dShape& s, bool want_dx = true);
// NCHW float image planes (B, C, H, W) flattened -> channels-last (B*H*W, C).
Mat nchw_to_channels_last(const float* data, int batch, int channels, int height, int width);

// ---- group norm (channels-last; groups of C/G channels over all pixels) -----
struct GroupNormCache {
  Mat xhat;  // (B*H*W, C)
  Mat rstd;  // (B, G)
};
// x (B*P, C) with P pixels per sample; gamma/beta (1, C).
Mat group_norm_forward(const Mat& x, int batch, int groups, const Mat& gamma, const Mat& beta,
                       float eps, GroupNormCache* cache);
Mat group_norm_backward(const Mat& dy, int batch, int groups, const GroupNormCache& cache,
                        const Mat& gamma, Mat* dgamma, Mat* dbeta);

}  // namespace olivia::model
