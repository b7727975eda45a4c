// Linear, LayerNorm, Embedding, Conv2d, GroupNorm, LoraAdapter.
#include "olivia/model/layers.hpp"

#include <cmath>

#include "olivia/model/error.hpp"

namespace olivia::model {

namespace {
Mat* grad_of(Param& p) { return p.requires_grad ? &p.grad : nullptr; }
}  // namespace

// ---- Linear ----
Linear::Linear(int in_features, int out_features, bool bias)
    : weight({out_features, in_features}), has_bias(bias) {
  if (bias) this->bias.reset({out_features});
}
Mat Linear::forward(const Mat& x, Cache* cache) const {
  if (cache) cache->x = x;
  return linear_forward(x, weight.value, has_bias ? &bias.value : nullptr);
}
Mat Linear::backward(const Mat& dy, const Cache& cache, bool want_dx) {
  return linear_backward(dy, cache.x, weight.value, grad_of(weight),
                         has_bias ? grad_of(bias) : nullptr, want_dx);
}
void Linear::parameters(const std::string& prefix, ParamList& out) {
  out.push_back({prefix + "weight", &weight});
  if (has_bias) out.push_back({prefix + "bias", &bias});
}
void Linear::init(Rng& rng) {
  init_fan_in_uniform(weight, in_features(), rng);
  if (has_bias) init_fan_in_uniform(bias, in_features(), rng);
}

// ---- LayerNorm ----
LayerNorm::LayerNorm(int channels, float e) : weight({channels}), bias({channels}), eps(e) {
  weight.value.setOnes();
}
Mat LayerNorm::forward(const Mat& x, Cache* cache) const {
  return layer_norm_forward(x, weight.value, bias.value, eps, cache);
}
Mat LayerNorm::backward(const Mat& dy, const Cache& cache) {
  return layer_norm_backward(dy, cache, weight.value, grad_of(weight), grad_of(bias));
}
void LayerNorm::parameters(const std::string& prefix, ParamList& out) {
  out.push_back({prefix + "weight", &weight});
  out.push_back({prefix + "bias", &bias});
}

// ---- LoRA ----
void LoraAdapter::reset(int in_features, int out_features, int rank, float alpha, Rng& rng) {
  A.reset({rank, in_features});
  B.reset({out_features, rank});
  init_fan_in_uniform(A, in_features, rng);
  scale = alpha / static_cast<float>(rank);
}

// ---- Embedding ----
Embedding::Embedding(int num_embeddings, int dim) : weight({num_embeddings, dim}) {}
Mat Embedding::forward(const std::vector<int32_t>& ids) const {
  return embedding_forward(weight.value, ids);
}
void Embedding::backward(const Mat& dy, const std::vector<int32_t>& ids) {
  if (weight.requires_grad) embedding_backward(dy, ids, weight.grad);
}
void Embedding::parameters(const std::string& prefix, ParamList& out) {
  out.push_back({prefix + "weight", &weight});
}

// ---- Conv2d ----
Conv2d::Conv2d(int in_ch, int out_ch, int k, int s, int p, bool bias)
    : weight({out_ch, in_ch, k, k}), has_bias(bias), in_channels(in_ch), out_channels(out_ch),
      kernel(k), stride(s), padding(p) {
  if (bias) this->bias.reset({out_ch});
}
Conv2dShape Conv2d::shape_for(int batch, int height, int width) const {
  Conv2dShape s;
  s.batch = batch;
  s.in_channels = in_channels;
  s.height = height;
  s.width = width;
  s.out_channels = out_channels;
  s.kernel = kernel;
  s.stride = stride;
  s.padding = padding;
  return s;
}
Mat Conv2d::forward(const Mat& x, int batch, int height, int width, Cache* cache) const {
  const Conv2dShape s = shape_for(batch, height, width);
  if (cache) {
    cache->x = x;
    cache->shape = s;
  }
  return conv2d_forward(x, weight.value, has_bias ? &bias.value : nullptr, s);
}
Mat Conv2d::backward(const Mat& dy, const Cache& cache, bool want_dx) {
  return conv2d_backward(dy, cache.x, weight.value, grad_of(weight),
                         has_bias ? grad_of(bias) : nullptr, cache.shape, want_dx);
}
void Conv2d::parameters(const std::string& prefix, ParamList& out) {
  out.push_back({prefix + "weight", &weight});
  if (has_bias) out.push_back({prefix + "bias", &bias});
}
void Conv2d::init(Rng& rng) {
  const int fan_in = in_channels * kernel * kernel;
  init_fan_in_uniform(weight, fan_in, rng);
  if (has_bias) init_fan_in_uniform(bias, fan_in, rng);
}

// ---- GroupNorm ----
GroupNorm::GroupNorm(int g, int channels, float e)
    : weight({channels}), bias({channels}), groups(g), eps(e) {
  if (g <= 0 || channels % g != 0)
    throw ModelError(ErrorKind::kInvalidArgument, "GroupNorm: channels not divisible by groups");
  weight.value.setOnes();
}
Mat GroupNorm::forward(const Mat& x, int batch, Cache* cache) const {
  return group_norm_forward(x, batch, groups, weight.value, bias.value, eps, cache);
}
Mat GroupNorm::backward(const Mat& dy, int batch, const Cache& cache) {
  return group_norm_backward(dy, batch, groups, cache, weight.value, grad_of(weight),
                             grad_of(bias));
}
void GroupNorm::parameters(const std::string& prefix, ParamList& out) {
  out.push_back({prefix + "weight", &weight});
  out.push_back({prefix + "bias", &bias});
}

}  // namespace olivia::model
