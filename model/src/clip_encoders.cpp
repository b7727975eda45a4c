// SC-CLIP encoders: CLIP's ResidualAttentionBlock, ImageEncoder (SCIE, CLIP ViT)
// and TextEncoder (SCTE, CLIP text transformer with Long-CLIP positions).
#include <algorithm>
#include <cmath>
#include <string>

#include "olivia/model/clip.hpp"
#include "olivia/model/error.hpp"

namespace olivia::model {

int heads_for_width(int width) { return std::max(1, width / 64); }

// ---- ResidualAttentionBlock -------------------------------------------------------
ResidualAttentionBlock::ResidualAttentionBlock(int width, int heads)
    : ln_1(width), ln_2(width), attn(width, heads), c_fc(width, 4 * width), c_proj(4 * width, width) {}

void ResidualAttentionBlock::parameters(const std::string& prefix, ParamList& out) {
  ln_1.parameters(prefix + "ln_1.", out);
  attn.parameters(prefix + "attn.", out);
  ln_2.parameters(prefix + "ln_2.", out);
  c_fc.parameters(prefix + "mlp.c_fc.", out);
  c_proj.parameters(prefix + "mlp.c_proj.", out);
}

void ResidualAttentionBlock::init(Rng& rng, int layers) {
  // CLIP's initialize_parameters
  const float w = static_cast<float>(attn.embed_dim());
  const float attn_std = 1.0f / std::sqrt(w);
  const float proj_std = attn_std / std::sqrt(2.0f * static_cast<float>(layers));
  const float fc_std = 1.0f / std::sqrt(2.0f * w);
  init_normal(attn.in_proj_weight, attn_std, rng);
  init_normal(attn.out_proj.weight, proj_std, rng);
  init_normal(c_fc.weight, fc_std, rng);
  init_normal(c_proj.weight, proj_std, rng);
  attn.in_proj_bias.value.setZero();
  attn.out_proj.bias.value.setZero();
  c_fc.bias.value.setZero();
  c_proj.bias.value.setZero();
}

Mat ResidualAttentionBlock::forward(const Mat& x, int batch, const AttentionMask& mask,
                                    Cache* cache) const {
  // x = x + attn(ln_1(x))
  Mat x1 = x + attn.forward(ln_1.forward(x, cache ? &cache->ln1 : nullptr), batch, mask,
                            cache ? &cache->attn : nullptr);
  // x = x + c_proj(QuickGELU(c_fc(ln_2(x))))
  Mat f = c_fc.forward(ln_2.forward(x1, cache ? &cache->ln2 : nullptr), cache ? &cache->fc : nullptr);
  Mat g = quick_gelu_forward(f);
  x1 += c_proj.forward(g, cache ? &cache->proj : nullptr);
  if (cache) cache->fc_out = std::move(f);
  return x1;
}

Mat ResidualAttentionBlock::backward(const Mat& dy, const Cache& c) {
  const Mat dg = c_proj.backward(dy, c.proj);
  const Mat df = quick_gelu_backward(dg, c.fc_out);
  Mat dx1 = dy + ln_2.backward(c_fc.backward(df, c.fc), c.ln2);
  const Mat dh = attn.backward(dx1, c.attn);
  dx1 += ln_1.backward(dh, c.ln1);
  return dx1;
}

// ---- ImageEncoder (SCIE) -------------------------------------------------------------
ImageEncoder::ImageEncoder(const ClipConfig& c)
    : conv1(3, c.vision_width, c.vision_patch_size, c.vision_patch_size, 0, false),
      class_embedding({c.vision_width}),
      positional_embedding({c.grid() * c.grid() + 1, c.vision_width}),
      ln_pre(c.vision_width), ln_post(c.vision_width), proj({c.vision_width, c.embed_dim}), cfg_(c) {
  for (int i = 0; i < c.vision_layers; ++i) resblocks.emplace_back(c.vision_width, c.vision_heads);
}

void ImageEncoder::parameters(ParamList& out) {
  conv1.parameters("visual.conv1.", out);
  out.push_back({"visual.class_embedding", &class_embedding});
  out.push_back({"visual.positional_embedding", &positional_embedding});
  ln_pre.parameters("visual.ln_pre.", out);
  for (size_t i = 0; i < resblocks.size(); ++i)
    resblocks[i].parameters("visual.transformer.resblocks." + std::to_string(i) + ".", out);
  ln_post.parameters("visual.ln_post.", out);
  out.push_back({"visual.proj", &proj});
}

void ImageEncoder::init(Rng& rng) {
  const float scale = 1.0f / std::sqrt(static_cast<float>(cfg_.vision_width));
  conv1.init(rng);
  init_normal(class_embedding, scale, rng);
  init_normal(positional_embedding, scale, rng);
  for (auto& b : resblocks) b.init(rng, cfg_.vision_layers);
  init_normal(proj, scale, rng);
}

namespace {
// NCHW images (B, 3, R, R) -> patch rows (B*g*g, 3*p*p) in conv weight order (c, ky, kx).
Mat patchify(const std::vector<float>& images, int batch, int res, int p) {
  const int g = res / p;
  Mat out(static_cast<Eigen::Index>(batch) * g * g, 3 * p * p);
  const size_t plane = static_cast<size_t>(res) * res;
  for (int b = 0; b < batch; ++b)
    for (int gy = 0; gy < g; ++gy)
      for (int gx = 0; gx < g; ++gx) {
        float* dst = out.row((static_cast<Eigen::Index>(b) * g + gy) * g + gx).data();
        for (int c = 0; c < 3; ++c) {
          const float* src = images.data() + (static_cast<size_t>(b) * 3 + c) * plane;
          for (int ky = 0; ky < p; ++ky) {
            const float* row = src + static_cast<size_t>(gy * p + ky) * res + gx * p;
            std::copy(row, row + p, dst + (c * p + ky) * p);
          }
        }
      }
  return out;
}
}  // namespace

Mat ImageEncoder::encode(const std::vector<float>& images, int batch) const {
  return forward(images, batch, nullptr);
}

Mat ImageEncoder::forward(const std::vector<float>& images, int batch, Cache* cache) const {
  const int r = cfg_.image_resolution, p = cfg_.vision_patch_size, g = cfg_.grid();
  const int w = cfg_.vision_width, l = g * g + 1;
  if (batch <= 0 || images.size() != static_cast<size_t>(batch) * 3 * r * r)
    throw ModelError(ErrorKind::kInvalidArgument,
                     "ImageEncoder: expected " + std::to_string(batch) + " images of 3x" +
                         std::to_string(r) + "x" + std::to_string(r) + " floats, got " +
                         std::to_string(images.size()) + " floats");
  Mat patches = patchify(images, batch, r, p);
  const Mat tok = linear_forward(patches, conv1.weight.value, nullptr);  // (B*g*g, W)
  Mat x(static_cast<Eigen::Index>(batch) * l, w);
  for (int b = 0; b < batch; ++b) {
    x.row(static_cast<Eigen::Index>(b) * l) = class_embedding.value.row(0) + positional_embedding.value.row(0);
    x.block(static_cast<Eigen::Index>(b) * l + 1, 0, l - 1, w) =
        tok.middleRows(static_cast<Eigen::Index>(b) * (l - 1), l - 1) + positional_embedding.value.bottomRows(l - 1);
  }
  if (cache) {
    cache->batch = batch;
    cache->patches = std::move(patches);
    cache->x0 = x;
    cache->blocks.assign(resblocks.size(), ResidualAttentionBlock::Cache{});
  }
  x = ln_pre.forward(x, cache ? &cache->ln_pre : nullptr);
  for (size_t i = 0; i < resblocks.size(); ++i)
    x = resblocks[i].forward(x, batch, {}, cache ? &cache->blocks[i] : nullptr);
  Mat cls(batch, w);
  for (int b = 0; b < batch; ++b) cls.row(b) = x.row(static_cast<Eigen::Index>(b) * l);
  Mat pooled = ln_post.forward(cls, cache ? &cache->ln_post : nullptr);
  Mat y(batch, cfg_.embed_dim);
  y.noalias() = pooled * proj.value;
  if (cache) cache->pooled = std::move(pooled);
  return y;
}

void ImageEncoder::backward(const Mat& dy, const Cache& c) {
  const int g = cfg_.grid(), w = cfg_.vision_width, l = g * g + 1, batch = c.batch;
  if (proj.requires_grad) proj.grad.noalias() += c.pooled.transpose() * dy;
  const Mat dpooled = dy * proj.value.transpose();
  const Mat dcls = ln_post.backward(dpooled, c.ln_post);
  Mat dx = Mat::Zero(static_cast<Eigen::Index>(batch) * l, w);
  for (int b = 0; b < batch; ++b) dx.row(static_cast<Eigen::Index>(b) * l) = dcls.row(b);
  for (size_t i = resblocks.size(); i-- > 0;) dx = resblocks[i].backward(dx, c.blocks[i]);
  dx = ln_pre.backward(dx, c.ln_pre);
  Mat dtok(static_cast<Eigen::Index>(batch) * (l - 1), w);
  for (int b = 0; b < batch; ++b) {
    const auto blk = dx.middleRows(static_cast<Eigen::Index>(b) * l, l);
    if (class_embedding.requires_grad) class_embedding.grad.row(0) += blk.row(0);
    if (positional_embedding.requires_grad) positional_embedding.grad += blk;
    dtok.middleRows(static_cast<Eigen::Index>(b) * (l - 1), l - 1) = blk.bottomRows(l - 1);
  }
  if (conv1.weight.requires_grad) conv1.weight.grad.noalias() += dtok.transpose() * c.patches;
}

// ---- TextEncoder (SCTE) ----------------------------------------------------------------
TextEncoder::TextEncoder(const ClipConfig& c)
    : token_embedding(c.vocab_size, c.text_width),
      positional_embedding({c.context_length, c.text_width}),
      positional_embedding_res({c.context_length, c.text_width}), ln_final(c.text_width),
      text_projection({c.text_width, c.embed_dim}), cfg_(c) {
  for (int i = 0; i < c.text_layers; ++i) resblocks.emplace_back(c.text_width, c.text_heads);
}

void TextEncoder::parameters(ParamList& out) {
  token_embedding.parameters("token_embedding.", out);
  out.push_back({"positional_embedding", &positional_embedding});
  out.push_back({"positional_embedding_res", &positional_embedding_res});
  for (size_t i = 0; i < resblocks.size(); ++i)
    resblocks[i].parameters("transformer.resblocks." + std::to_string(i) + ".", out);
  ln_final.parameters("ln_final.", out);
  out.push_back({"text_projection", &text_projection});
}

void TextEncoder::init(Rng& rng) {
  init_normal(token_embedding.weight, 0.02f, rng);
  init_normal(positional_embedding, 0.01f, rng);
  positional_embedding_res.value = positional_embedding.value;
  for (auto& b : resblocks) b.init(rng, cfg_.text_layers);
  init_normal(text_projection, 1.0f / std::sqrt(static_cast<float>(cfg_.text_width)), rng);
}

Mat TextEncoder::encode(const std::vector<std::vector<int32_t>>& tokens) const {
  return forward(tokens, nullptr);
}

Mat TextEncoder::forward(const std::vector<std::vector<int32_t>>& tokens, Cache* cache) const {
  const int batch = static_cast<int>(tokens.size()), w = cfg_.text_width;
  if (batch == 0) throw ModelError(ErrorKind::kInvalidArgument, "TextEncoder: empty batch");
  int t = 0;
  for (const auto& row : tokens) {
    if (row.empty()) throw ModelError(ErrorKind::kInvalidArgument, "TextEncoder: empty token row");
    if (static_cast<int>(row.size()) > cfg_.context_length)
      throw ModelError(ErrorKind::kInvalidArgument,
                       "TextEncoder: " + std::to_string(row.size()) + " tokens exceed the context of " +
                           std::to_string(cfg_.context_length));
    t = std::max(t, static_cast<int>(row.size()));
  }
  std::vector<int32_t> ids(static_cast<size_t>(batch) * t, 0);
  std::vector<int> eot(batch);
  for (int b = 0; b < batch; ++b) {
    std::copy(tokens[b].begin(), tokens[b].end(), ids.begin() + static_cast<long>(b) * t);
    eot[b] = static_cast<int>(std::max_element(tokens[b].begin(), tokens[b].end()) - tokens[b].begin());
  }
  Mat x = token_embedding.forward(ids);  // (B*T, W)
  // Long-CLIP: pos = mask1 * positional_embedding + mask2 * positional_embedding_res
  const int keep = std::min(cfg_.pos_keep, t);
  for (int b = 0; b < batch; ++b) {
    x.middleRows(static_cast<Eigen::Index>(b) * t, keep) += positional_embedding.value.topRows(keep);
    if (t > keep)
      x.middleRows(static_cast<Eigen::Index>(b) * t + keep, t - keep) +=
          positional_embedding_res.value.middleRows(keep, t - keep);
  }
  AttentionMask mask;
  mask.causal = true;
  if (cache) cache->blocks.assign(resblocks.size(), ResidualAttentionBlock::Cache{});
  for (size_t i = 0; i < resblocks.size(); ++i)
    x = resblocks[i].forward(x, batch, mask, cache ? &cache->blocks[i] : nullptr);
  Mat pooled_in(batch, w);
  for (int b = 0; b < batch; ++b) pooled_in.row(b) = x.row(static_cast<Eigen::Index>(b) * t + eot[b]);
  Mat pooled = ln_final.forward(pooled_in, cache ? &cache->ln_final : nullptr);
  Mat y(batch, cfg_.embed_dim);
  y.noalias() = pooled * text_projection.value;
  if (cache) {
    cache->ids = std::move(ids);
    cache->eot = std::move(eot);
    cache->batch = batch;
    cache->t = t;
    cache->pooled_in = std::move(pooled_in);
    cache->pooled = std::move(pooled);
  }
  return y;
}

void TextEncoder::backward(const Mat& dy, const Cache& c) {
  const int batch = c.batch, t = c.t, w = cfg_.text_width;
  if (text_projection.requires_grad) text_projection.grad.noalias() += c.pooled.transpose() * dy;
  const Mat dpooled = ln_final.backward(dy * text_projection.value.transpose(), c.ln_final);
  Mat dx = Mat::Zero(static_cast<Eigen::Index>(batch) * t, w);
  for (int b = 0; b < batch; ++b) dx.row(static_cast<Eigen::Index>(b) * t + c.eot[b]) = dpooled.row(b);
  for (size_t i = resblocks.size(); i-- > 0;) dx = resblocks[i].backward(dx, c.blocks[i]);
  token_embedding.backward(dx, c.ids);
  const int keep = std::min(cfg_.pos_keep, t);
  for (int b = 0; b < batch; ++b) {
    if (positional_embedding.requires_grad)
      positional_embedding.grad.topRows(keep) += dx.middleRows(static_cast<Eigen::Index>(b) * t, keep);
    if (t > keep && positional_embedding_res.requires_grad)
      positional_embedding_res.grad.middleRows(keep, t - keep) +=
          dx.middleRows(static_cast<Eigen::Index>(b) * t + keep, t - keep);
  }
}

}  // namespace olivia::model
