// Layers: parameters + forward/backward over the ops of ops.hpp.
// Contract (every layer):
//   Y forward(X, ..., Cache* cache) const   cache == nullptr: inference, no state
//                                             touched, safe to call concurrently;
//                                             else the cache keeps what backward needs.
//   dX backward(dY, const Cache&)            accumulates into the Params' grad
//                                             (skipped when !requires_grad).
//   parameters(prefix, out)                  appends (prefix + tensor name, Param*)
//                                             using PyTorch's state_dict names.
// Shapes: model/README.md (B batch, T/S sequence lengths, C channels, H hidden).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "olivia/model/ops.hpp"
#include "olivia/model/tensor.hpp"

namespace olivia::model {

// y = x W^T + b. Names: weight (out, in), bias (out).
class Linear {
 public:
  Linear() = default;
  Linear(int in_features, int out_features, bool bias = true);
  struct Cache {
    Mat x;
  };
  Mat forward(const Mat& x, Cache* cache) const;  // (N, in) -> (N, out)
  Mat backward(const Mat& dy, const Cache& cache, bool want_dx = true);
  void parameters(const std::string& prefix, ParamList& out);
  void init(Rng& rng);  // PyTorch default (fan-in uniform)
  int in_features() const { return static_cast<int>(weight.value.cols()); }
  int out_features() const { return static_cast<int>(weight.value.rows()); }

  Param weight;
  Param bias;  // empty shape when the layer has no bias
  bool has_bias = true;
};

// Names: weight (C), bias (C). eps 1e-5 as PyTorch.
class LayerNorm {
 public:
  LayerNorm() = default;
  explicit LayerNorm(int channels, float eps = 1e-5f);
  using Cache = LayerNormCache;
  Mat forward(const Mat& x, Cache* cache) const;  // (N, C) -> (N, C)
  Mat backward(const Mat& dy, const Cache& cache);
  void parameters(const std::string& prefix, ParamList& out);

  Param weight;
  Param bias;
  float eps = 1e-5f;
};

// Low-rank adapter for one projection: W_eff = W + (alpha / r) B A,
// A (r, in) ~ U(-1/sqrt(in), 1/sqrt(in)) (seeded), B (out, r) = 0, so the adapted
// layer starts equal to the base one.
struct LoraAdapter {
  Param A;
  Param B;
  float scale = 1.0f;  // alpha / r
  void reset(int in_features, int out_features, int rank, float alpha, Rng& rng);
};

// Masks for attention. key_padding: B*S bytes, row-major (b, s), nonzero = the
// key is padding and is ignored (PyTorch key_padding_mask semantics).
// causal: query t sees keys s <= t (self-attention, T == S).
struct AttentionMask {
  bool causal = false;
  const std::vector<uint8_t>* key_padding = nullptr;
};

// torch.nn.MultiheadAttention (batch_first semantics, kdim = vdim = C):
// names in_proj_weight (3C, C), in_proj_bias (3C), out_proj.weight (C, C),
// out_proj.bias (C). Scale 1/sqrt(C / heads).
// Self-attention: x (B*T, C) -> (B*T, C).
// Cross-attention: query (B*T, C), memory (B*S, C) -> (B*T, C).
class MultiHeadAttention {
 public:
  MultiHeadAttention() = default;
  MultiHeadAttention(int embed_dim, int num_heads);
  struct Cache {
    Mat query_in, memory_in;  // inputs (memory_in empty for self-attention)
    Mat q, k, v;              // projected (B*T, C), (B*S, C), (B*S, C)
    std::vector<Mat> probs;   // B*heads matrices (T, S), softmax output
    Mat context;              // (B*T, C) before out_proj
    Linear::Cache out_cache;
    int batch = 0, t = 0, s = 0;
    bool self = true;
  };
  Mat forward(const Mat& x, int batch, const AttentionMask& mask, Cache* cache) const;
  Mat forward_cross(const Mat& query, const Mat& memory, int batch, const AttentionMask& mask,
                    Cache* cache) const;
  // Self-attention backward: returns dx.
  Mat backward(const Mat& dy, const Cache& cache);
  // Cross-attention backward: dquery (B*T, C) and dmemory (B*S, C).
  void backward_cross(const Mat& dy, const Cache& cache, Mat* dquery, Mat* dmemory);
  void parameters(const std::string& prefix, ParamList& out);
  void init(Rng& rng);  // xavier-uniform in_proj, zero biases, as PyTorch

  // LoRA (r = 4 in the LLU) on q, k, v and out. While enabled, forward uses the
  // adapted weights and backward fills the adapters' grads (and the base
  // weights' grads only if they require grad). Names: lora_{q,k,v,out}.{A,B}.
  void enable_lora(int rank, float alpha, Rng& rng);
  void merge_lora();  // folds the adapters into the base weights and drops them
  bool has_lora() const { return lora_.has_value(); }

  int embed_dim() const { return static_cast<int>(in_proj_weight.value.cols()); }
  int num_heads = 1;
  Param in_proj_weight;
  Param in_proj_bias;
  Linear out_proj;

 private:
  struct Lora {
    LoraAdapter q, k, v, out;
  };
  std::optional<Lora> lora_;
  Mat effective_in_proj() const;
  Mat effective_out_proj() const;
  // The in and out projection weights a forward pass uses: the stored ones, or, with
  // LoRA, the adapted ones kept in `tmp`.
  std::pair<const Mat*, const Mat*> proj_weights(std::pair<Mat, Mat>& tmp) const;
  // The start of both backward passes: through out_proj (dW_out; its bias grad is
  // accumulated), then through attend() to dq (B*T, C), dk, dv (B*S, C).
  struct QkvGrads {
    Mat dW_out, dq, dk, dv;
  };
  QkvGrads backward_to_qkv(const Mat& dy, const Cache& cache);
  using ConstView = Eigen::Ref<const Mat, 0, Eigen::OuterStride<>>;
  Mat attend(const ConstView& q, const ConstView& k, const ConstView& v, int batch, int t, int s,
             const AttentionMask& mask, Cache* cache) const;
  void accumulate_proj_grads(const Mat& dW_in, const Mat& dW_out);
};

// Embedding table: name weight (V, C).
class Embedding {
 public:
  Embedding() = default;
  Embedding(int num_embeddings, int dim);
  Mat forward(const std::vector<int32_t>& ids) const;  // N ids -> (N, C)
  void backward(const Mat& dy, const std::vector<int32_t>& ids);
  void parameters(const std::string& prefix, ParamList& out);
  Param weight;
};

// Conv2d, channels-last (see ops.hpp). Names weight (O, I, k, k), bias (O).
class Conv2d {
 public:
  Conv2d() = default;
  Conv2d(int in_channels, int out_channels, int kernel, int stride, int padding, bool bias);
  struct Cache {
    Mat x;
    Conv2dShape shape;
  };
  // x (B*H*W, Cin) -> (B*Ho*Wo, Cout).
  Mat forward(const Mat& x, int batch, int height, int width, Cache* cache) const;
  Mat backward(const Mat& dy, const Cache& cache, bool want_dx = true);
  void parameters(const std::string& prefix, ParamList& out);
  void init(Rng& rng);
  Conv2dShape shape_for(int batch, int height, int width) const;

  Param weight;
  Param bias;
  bool has_bias = true;
  int in_channels = 0, out_channels = 0, kernel = 1, stride = 1, padding = 0;
};

// GroupNorm (channels-last). Names weight (C), bias (C).
class GroupNorm {
 public:
  GroupNorm() = default;
  GroupNorm(int groups, int channels, float eps = 1e-5f);
  using Cache = GroupNormCache;
  Mat forward(const Mat& x, int batch, Cache* cache) const;  // (B*P, C) -> (B*P, C)
  Mat backward(const Mat& dy, int batch, const Cache& cache);
  void parameters(const std::string& prefix, ParamList& out);
  Param weight;
  Param bias;
  int groups = 1;
  float eps = 1e-5f;
};

// torch.nn.GRU, one layer, PyTorch gate order (r, z, n):
//   r = σ(W_ir x + b_ir + W_hr h + b_hr)
//   z = σ(W_iz x + b_iz + W_hz h + b_hz)
//   n = tanh(W_in x + b_in + r ⊙ (W_hn h + b_hn))
//   h' = (1 - z) ⊙ n + z ⊙ h
// Names weight_ih_l0 (3H, I), weight_hh_l0 (3H, H), bias_ih_l0 (3H), bias_hh_l0 (3H).
class GRU {
 public:
  GRU() = default;
  GRU(int input_size, int hidden_size);
  struct StepCache {
    Mat x, h_prev, r, z, n, hn;  // hn = W_hn h + b_hn
  };
  struct Cache {
    std::vector<StepCache> steps;
  };
  // One step: x (B, I), h (B, H) -> h' (B, H).
  Mat step(const Mat& x, const Mat& h, StepCache* cache) const;
  // Backward of one step: dh_next (B, H) -> returns dh_prev, dx when non-null.
  Mat step_backward(const Mat& dh_next, const StepCache& cache, Mat* dx);
  // Sequence: xs T matrices (B, I), h0 (B, H) -> T outputs (B, H) (the hidden states).
  std::vector<Mat> forward(const std::vector<Mat>& xs, const Mat& h0, Cache* cache) const;
  // dys: gradient w.r.t. each output (B, H) (empty matrices allowed = zero).
  // Returns dh0; dxs filled when non-null.
  Mat backward(const std::vector<Mat>& dys, const Cache& cache, std::vector<Mat>* dxs);
  void parameters(const std::string& prefix, ParamList& out);
  void init(Rng& rng);  // U(-1/sqrt(H), 1/sqrt(H)), as PyTorch
  int hidden_size() const { return static_cast<int>(weight_hh.value.cols()); }
  int input_size() const { return static_cast<int>(weight_ih.value.cols()); }

  Param weight_ih, weight_hh, bias_ih, bias_hh;
};

}  // namespace olivia::model
