// Multi-head self- and cross-attention (torch.nn.MultiheadAttention semantics),
// with causal and key-padding masks and optional LoRA on q, k, v, out.
#include <cmath>
#include <limits>
#include <string>

#include "olivia/model/error.hpp"
#include "olivia/model/layers.hpp"

namespace olivia::model {

MultiHeadAttention::MultiHeadAttention(int embed_dim, int heads)
    : num_heads(heads), in_proj_weight({3 * embed_dim, embed_dim}), in_proj_bias({3 * embed_dim}),
      out_proj(embed_dim, embed_dim, true) {
  if (heads <= 0 || embed_dim % heads != 0)
    throw ModelError(ErrorKind::kInvalidArgument,
                     "attention: width " + std::to_string(embed_dim) +
                         " not divisible by heads " + std::to_string(heads));
}

void MultiHeadAttention::parameters(const std::string& prefix, ParamList& out) {
  out.push_back({prefix + "in_proj_weight", &in_proj_weight});
  out.push_back({prefix + "in_proj_bias", &in_proj_bias});
  out_proj.parameters(prefix + "out_proj.", out);
  if (lora_) {
    const std::pair<const char*, LoraAdapter*> ads[] = {
        {"lora_q.", &lora_->q}, {"lora_k.", &lora_->k}, {"lora_v.", &lora_->v},
        {"lora_out.", &lora_->out}};
    for (auto& [n, a] : ads) {
      out.push_back({prefix + n + "A", &a->A});
      out.push_back({prefix + n + "B", &a->B});
    }
  }
}

void MultiHeadAttention::init(Rng& rng) {
  const int c = embed_dim();
  init_uniform(in_proj_weight, std::sqrt(6.0f / static_cast<float>(c + 3 * c)), rng);
  in_proj_bias.value.setZero();
  out_proj.init(rng);
  out_proj.bias.value.setZero();
}

void MultiHeadAttention::enable_lora(int rank, float alpha, Rng& rng) {
  const int c = embed_dim();
  Lora l;
  l.q.reset(c, c, rank, alpha, rng);
  l.k.reset(c, c, rank, alpha, rng);
  l.v.reset(c, c, rank, alpha, rng);
  l.out.reset(c, c, rank, alpha, rng);
  lora_ = std::move(l);
}

void MultiHeadAttention::merge_lora() {
  if (!lora_) return;
  in_proj_weight.value = effective_in_proj();
  out_proj.weight.value = effective_out_proj();
  lora_.reset();
}

Mat MultiHeadAttention::effective_in_proj() const {
  Mat w = in_proj_weight.value;
  if (lora_) {
    const int c = embed_dim();
    const LoraAdapter* ads[3] = {&lora_->q, &lora_->k, &lora_->v};
    for (int i = 0; i < 3; ++i)
      w.middleRows(i * c, c).noalias() += ads[i]->scale * (ads[i]->B.value * ads[i]->A.value);
  }
  return w;
}

Mat MultiHeadAttention::effective_out_proj() const {
  Mat w = out_proj.weight.value;
  if (lora_) w.noalias() += lora_->out.scale * (lora_->out.B.value * lora_->out.A.value);
  return w;
}

std::pair<const Mat*, const Mat*> MultiHeadAttention::proj_weights(std::pair<Mat, Mat>& tmp) const {
  if (!lora_) return {&in_proj_weight.value, &out_proj.weight.value};
  tmp.first = effective_in_proj();
  tmp.second = effective_out_proj();
  return {&tmp.first, &tmp.second};
}

// q (B*T, C), k/v (B*S, C) -> context (B*T, C). The (batch, head) pairs are
// independent; with several threads they run in parallel (OpenMP).
Mat MultiHeadAttention::attend(const ConstView& q, const ConstView& k, const ConstView& v, int batch,
                               int t, int s, const AttentionMask& mask, Cache* cache) const {
  const int c = embed_dim(), d = c / num_heads;
  const float scale = 1.0f / std::sqrt(static_cast<float>(d));
  const float ninf = -std::numeric_limits<float>::infinity();
  if (mask.key_padding && mask.key_padding->size() != static_cast<size_t>(batch) * s)
    throw ModelError(ErrorKind::kInvalidArgument, "attention: key_padding size != B*S");
  if (mask.causal && t != s)
    throw ModelError(ErrorKind::kInvalidArgument, "attention: causal mask needs T == S");
  Mat context(static_cast<Eigen::Index>(batch) * t, c);
  if (cache) cache->probs.assign(static_cast<size_t>(batch) * num_heads, Mat());
  const int pairs = batch * num_heads;
  const bool parallel = pairs > 1 && Eigen::nbThreads() > 1 &&
                        static_cast<double>(pairs) * t * s * d > 2.0e5;
#pragma omp parallel for schedule(static) if (parallel)
  for (int i = 0; i < pairs; ++i) {
    const int b = i / num_heads, h = i % num_heads;
    Mat scores(t, s);
    scores.noalias() = q.block(b * t, h * d, t, d) * k.block(b * s, h * d, s, d).transpose();
    scores *= scale;
    if (mask.causal)
      for (int r = 0; r < t; ++r)
        for (int j = r + 1; j < s; ++j) scores(r, j) = ninf;
    if (mask.key_padding)
      for (int j = 0; j < s; ++j)
        if ((*mask.key_padding)[static_cast<size_t>(b) * s + j]) scores.col(j).setConstant(ninf);
    softmax_rows_inplace(scores);
    context.block(b * t, h * d, t, d).noalias() = scores * v.block(b * s, h * d, s, d);
    if (cache) cache->probs[static_cast<size_t>(i)] = std::move(scores);
  }
  return context;
}

namespace {
// Keeps in `cache` what backward needs (memory_in empty for self-attention).
void keep(MultiHeadAttention::Cache& cache, bool self, const Mat& query_in, const Mat& memory_in, Mat q,
          Mat k, Mat v, Mat context, int batch, int t, int s) {
  cache.query_in = query_in;
  cache.memory_in = memory_in;
  cache.q = std::move(q);
  cache.k = std::move(k);
  cache.v = std::move(v);
  cache.context = std::move(context);
  cache.batch = batch;
  cache.t = t;
  cache.s = s;
  cache.self = self;
}
}  // namespace

Mat MultiHeadAttention::forward(const Mat& x, int batch, const AttentionMask& mask,
                                Cache* cache) const {
  const int c = embed_dim();
  if (x.cols() != c || batch <= 0 || x.rows() % batch != 0)
    throw ModelError(ErrorKind::kInvalidArgument, "attention: input is not (B*T, C)");
  const int t = static_cast<int>(x.rows() / batch);
  std::pair<Mat, Mat> tmp;
  const auto [w_in, w_out] = proj_weights(tmp);
  const Mat qkv = linear_forward(x, *w_in, &in_proj_bias.value);  // (B*T, 3C)
  Mat ctx = attend(qkv.leftCols(c), qkv.middleCols(c, c), qkv.rightCols(c), batch, t, t, mask, cache);
  Mat y = linear_forward(ctx, *w_out, &out_proj.bias.value);
  if (cache) {
    keep(*cache, true, x, Mat(), qkv.leftCols(c), qkv.middleCols(c, c), qkv.rightCols(c), std::move(ctx),
         batch, t, t);
  }
  return y;
}

Mat MultiHeadAttention::forward_cross(const Mat& query, const Mat& memory, int batch,
                                      const AttentionMask& mask, Cache* cache) const {
  const int c = embed_dim();
  if (query.cols() != c || memory.cols() != c || batch <= 0 || query.rows() % batch != 0 ||
      memory.rows() % batch != 0)
    throw ModelError(ErrorKind::kInvalidArgument, "cross-attention: inputs are not (B*T, C), (B*S, C)");
  const int t = static_cast<int>(query.rows() / batch), s = static_cast<int>(memory.rows() / batch);
  std::pair<Mat, Mat> tmp;
  const auto [w_in, w_out] = proj_weights(tmp);
  const Mat bq = in_proj_bias.value.leftCols(c), bkv = in_proj_bias.value.rightCols(2 * c);
  Mat q = linear_forward(query, w_in->topRows(c), &bq);
  const Mat kv = linear_forward(memory, w_in->bottomRows(2 * c), &bkv);
  Mat ctx = attend(q, kv.leftCols(c), kv.rightCols(c), batch, t, s, mask, cache);
  Mat y = linear_forward(ctx, *w_out, &out_proj.bias.value);
  if (cache) {
    keep(*cache, false, query, memory, std::move(q), kv.leftCols(c), kv.rightCols(c), std::move(ctx), batch,
         t, s);
  }
  return y;
}

void MultiHeadAttention::accumulate_proj_grads(const Mat& dW_in, const Mat& dW_out) {
  if (in_proj_weight.requires_grad) in_proj_weight.grad += dW_in;
  if (out_proj.weight.requires_grad) out_proj.weight.grad += dW_out;
  if (!lora_) return;
  const int c = embed_dim();
  LoraAdapter* ads[3] = {&lora_->q, &lora_->k, &lora_->v};
  auto acc = [](LoraAdapter& a, const Mat& dW) {
    // W_eff = W + s B A: dA = s B^T dW, dB = s dW A^T
    if (a.A.requires_grad) a.A.grad.noalias() += a.scale * (a.B.value.transpose() * dW);
    if (a.B.requires_grad) a.B.grad.noalias() += a.scale * (dW * a.A.value.transpose());
  };
  for (int i = 0; i < 3; ++i) acc(*ads[i], dW_in.middleRows(i * c, c));
  acc(lora_->out, dW_out);
}

namespace {
// Backward through attend(): fills dq (B*T, C), dk, dv (B*S, C) from dctx.
void attend_backward(const Mat& dctx, const MultiHeadAttention::Cache& cache, int heads, Mat& dq,
                     Mat& dk, Mat& dv) {
  const int c = static_cast<int>(cache.q.cols()), d = c / heads, t = cache.t, s = cache.s;
  const float scale = 1.0f / std::sqrt(static_cast<float>(d));
  dq = Mat::Zero(cache.q.rows(), c);
  dk = Mat::Zero(cache.k.rows(), c);
  dv = Mat::Zero(cache.v.rows(), c);
  for (int b = 0; b < cache.batch; ++b)
    for (int h = 0; h < heads; ++h) {
      const Mat& p = cache.probs[static_cast<size_t>(b) * heads + h];  // (T, S)
      const Mat dctx_bh = dctx.block(b * t, h * d, t, d);
      dv.block(b * s, h * d, s, d).noalias() += p.transpose() * dctx_bh;
      const Mat dp = dctx_bh * cache.v.block(b * s, h * d, s, d).transpose();
      const Mat ds = softmax_rows_backward(dp, p) * scale;
      dq.block(b * t, h * d, t, d).noalias() += ds * cache.k.block(b * s, h * d, s, d);
      dk.block(b * s, h * d, s, d).noalias() += ds.transpose() * cache.q.block(b * t, h * d, t, d);
    }
}
}  // namespace

MultiHeadAttention::QkvGrads MultiHeadAttention::backward_to_qkv(const Mat& dy, const Cache& cache) {
  const int c = embed_dim();
  QkvGrads g;
  g.dW_out = Mat::Zero(c, c);
  Mat* db_out = out_proj.bias.requires_grad ? &out_proj.bias.grad : nullptr;
  const Mat dctx = linear_backward(dy, cache.context, effective_out_proj(), &g.dW_out, db_out);
  attend_backward(dctx, cache, num_heads, g.dq, g.dk, g.dv);
  return g;
}

Mat MultiHeadAttention::backward(const Mat& dy, const Cache& cache) {
  if (!cache.self) throw ModelError(ErrorKind::kInternal, "attention: backward on a cross cache");
  const int c = embed_dim();
  const QkvGrads g = backward_to_qkv(dy, cache);
  Mat dqkv(g.dq.rows(), 3 * c);
  dqkv << g.dq, g.dk, g.dv;
  Mat dW_in = Mat::Zero(3 * c, c);
  Mat* db_in = in_proj_bias.requires_grad ? &in_proj_bias.grad : nullptr;
  Mat dx = linear_backward(dqkv, cache.query_in, effective_in_proj(), &dW_in, db_in);
  accumulate_proj_grads(dW_in, g.dW_out);
  return dx;
}

void MultiHeadAttention::backward_cross(const Mat& dy, const Cache& cache, Mat* dquery,
                                        Mat* dmemory) {
  if (cache.self) throw ModelError(ErrorKind::kInternal, "attention: backward_cross on a self cache");
  const int c = embed_dim();
  const QkvGrads g = backward_to_qkv(dy, cache);
  Mat dkv(g.dk.rows(), 2 * c);
  dkv << g.dk, g.dv;
  const Mat w_in = effective_in_proj();
  Mat dWq = Mat::Zero(c, c), dWkv = Mat::Zero(2 * c, c);
  Mat dbq = Mat::Zero(1, c), dbkv = Mat::Zero(1, 2 * c);
  Mat dqi = linear_backward(g.dq, cache.query_in, w_in.topRows(c), &dWq, &dbq);
  Mat dmi = linear_backward(dkv, cache.memory_in, w_in.bottomRows(2 * c), &dWkv, &dbkv);
  Mat dW_in(3 * c, c);
  dW_in << dWq, dWkv;
  if (in_proj_bias.requires_grad) {
    in_proj_bias.grad.leftCols(c) += dbq;
    in_proj_bias.grad.rightCols(2 * c) += dbkv;
  }
  accumulate_proj_grads(dW_in, g.dW_out);
  if (dquery) *dquery = std::move(dqi);
  if (dmemory) *dmemory = std::move(dmi);
}

}  // namespace olivia::model
