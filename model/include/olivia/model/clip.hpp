// SC-CLIP encoders (paper IV-A): ImageEncoder = SCIE F_I (CLIP ViT), TextEncoder =
// SCTE F_T (CLIP text transformer with Long-CLIP's 248 positions), and ClipModel,
// which holds both plus logit_scale and loads a model directory. Tensor names
// are OpenAI CLIP's state_dict names; sizes are inferred from the tensors.
//
// Thread safety: encode_* (inference) is const and allocates its own scratch, so
// many threads may call it on one immutable model. forward_train/backward use a
// caller-owned cache and accumulate into the Params' grads (one trainer at a time).
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "olivia/model/layers.hpp"
#include "olivia/model/safetensors.hpp"
#include "olivia/model/tensor.hpp"

namespace olivia::model {

// Sizes of a CLIP model (the fields of CLIP's build_model). Inferred from weights
// by ClipConfig::from_weights; config.json may add tokenizer/preprocessing fields.
struct ClipConfig {
  int embed_dim = 512;
  // vision
  int image_resolution = 224;
  int vision_layers = 12;
  int vision_width = 768;
  int vision_patch_size = 16;
  int vision_heads = 12;  // width / 64 (CLIP), at least 1
  // text
  int context_length = 248;  // Long-CLIP
  int vocab_size = 49408;
  int text_width = 512;
  int text_heads = 8;
  int text_layers = 12;
  int pos_keep = 20;  // Long-CLIP: positional_embedding for rows < 20, _res for rows >= 20

  static ClipConfig from_weights(const SafetensorsFile& f);
  // Named presets: "lite" (width 128, 4 layers, 64 px, patch 16, embed 128,
  // vocab 4096, context 248) and "vitb16" (ViT-B/16 + CLIP text, context 248).
  static ClipConfig preset(const std::string& name);
  int grid() const { return image_resolution / vision_patch_size; }
  void validate() const;  // throws ModelError listing every problem
};

// heads = width / 64 as CLIP (at least 1): the lite width 128 gives 2 heads.
int heads_for_width(int width);

// CLIP's ResidualAttentionBlock: x += attn(ln_1(x)); x += c_proj(QuickGELU(c_fc(ln_2(x)))).
class ResidualAttentionBlock {
 public:
  ResidualAttentionBlock() = default;
  ResidualAttentionBlock(int width, int heads);
  struct Cache {
    LayerNorm::Cache ln1, ln2;
    MultiHeadAttention::Cache attn;
    Linear::Cache fc, proj;
    Mat fc_out;  // pre-activation (N, 4C)
  };
  // x (B*T, C) -> (B*T, C)
  Mat forward(const Mat& x, int batch, const AttentionMask& mask, Cache* cache) const;
  Mat backward(const Mat& dy, const Cache& cache);
  void parameters(const std::string& prefix, ParamList& out);
  void init(Rng& rng, int layers);

  LayerNorm ln_1, ln_2;
  MultiHeadAttention attn;
  Linear c_fc, c_proj;
};

// SCIE: CLIP VisionTransformer. Input images: (B, 3, R, R) float planes, CLIP-
// normalised, flattened NCHW (the output of preprocess). Output (B, embed_dim),
// NOT normalised.
class ImageEncoder {
 public:
  ImageEncoder() = default;
  explicit ImageEncoder(const ClipConfig& c);
  struct Cache {
    Mat patches;  // im2col of the input (B*g*g, 3*p*p)
    Mat x0;       // tokens after class + pos (B*L, W), input of ln_pre
    LayerNorm::Cache ln_pre, ln_post;
    std::vector<ResidualAttentionBlock::Cache> blocks;
    Mat pooled;   // ln_post output (B, W)
    int batch = 0;
  };
  Mat encode(const std::vector<float>& images, int batch) const;  // inference
  Mat forward(const std::vector<float>& images, int batch, Cache* cache) const;
  // dy (B, embed_dim). Accumulates grads; nothing returned (inputs are images).
  void backward(const Mat& dy, const Cache& cache);
  void parameters(ParamList& out);  // "visual.*"
  void init(Rng& rng);              // CLIP's initialisation scheme
  const ClipConfig& config() const { return cfg_; }

  Conv2d conv1;          // visual.conv1.weight (W, 3, p, p), no bias
  Param class_embedding;       // (W)
  Param positional_embedding;  // (g*g + 1, W)
  LayerNorm ln_pre, ln_post;
  std::vector<ResidualAttentionBlock> resblocks;
  Param proj;  // (W, embed_dim)

 private:
  ClipConfig cfg_;
};

// SCTE: CLIP text transformer with Long-CLIP positions. Input: token id rows
// (start token ... end token, the end token has the largest id so argmax finds it),
// each at most context_length long, no padding needed. Output (B, embed_dim),
// NOT normalised. Rows are processed up to the longest row; with the causal mask
// this equals CLIP's fixed-context result exactly.
class TextEncoder {
 public:
  TextEncoder() = default;
  explicit TextEncoder(const ClipConfig& c);
  struct Cache {
    std::vector<int32_t> ids;  // (B*T) padded with 0
    std::vector<int> eot;      // per row, argmax position
    int batch = 0, t = 0;
    std::vector<ResidualAttentionBlock::Cache> blocks;
    Mat pooled_in;  // (B, W) EOT rows before ln_final
    LayerNorm::Cache ln_final;
    Mat pooled;     // (B, W) after ln_final
  };
  Mat encode(const std::vector<std::vector<int32_t>>& tokens) const;  // inference
  Mat forward(const std::vector<std::vector<int32_t>>& tokens, Cache* cache) const;
  void backward(const Mat& dy, const Cache& cache);
  void parameters(ParamList& out);  // token_embedding.weight, positional_embedding, ...
  void init(Rng& rng);
  const ClipConfig& config() const { return cfg_; }

  Embedding token_embedding;       // (V, W)
  Param positional_embedding;      // (ctx, W), used for rows < pos_keep
  Param positional_embedding_res;  // (ctx, W), used for rows >= pos_keep
  std::vector<ResidualAttentionBlock> resblocks;
  LayerNorm ln_final;
  Param text_projection;  // (W, embed_dim)

 private:
  ClipConfig cfg_;
};

// Long-CLIP's stretch of an N-position table (N = 77 for CLIP) to 4N - 3*keep
// positions (248): rows < keep copied, the rest linearly interpolated x4 with
// the last 4 rows extrapolated from the last step. pos (N, W) -> (4N - 3 keep, W).
Mat stretch_positional_embedding(const Mat& pos, int keep = 20);

// The SC-CLIP model: both encoders plus logit_scale (s = exp(logit_scale), Eq. 3).
class ClipModel {
 public:
  ClipModel() = default;
  explicit ClipModel(const ClipConfig& c);
  // Loads DIR/model.safetensors (+ DIR/config.json when present). The text encoder
  // runs at the context length the checkpoint has (a plain CLIP at 77 positions
  // stays CLIP). Long-CLIP's stretch of the table (77 -> 248, stretch_positional_embedding)
  // happens only when asked: `stretch_to` > 0 here, or config.json's "context_length"
  // differing from the stored table; positions_note() says which was done. A missing
  // positional_embedding_res is a copy of positional_embedding. Missing/mis-shaped
  // tensors throw, naming them.
  static std::shared_ptr<ClipModel> load(const std::filesystem::path& dir, int stretch_to = 0);
  // The same from a weights file already open and config.json already parsed (its
  // "clip" section or the whole object; an empty or null object: none), so that a
  // model version's loader reads each file once.
  static std::shared_ptr<ClipModel> load(const SafetensorsFile& weights, const nlohmann::json& config,
                                         int stretch_to = 0);
  static std::shared_ptr<ClipModel> random(const ClipConfig& c, uint64_t seed);
  void save(const std::filesystem::path& dir) const;  // model.safetensors + config.json

  ParamList parameters();  // all tensors, CLIP state_dict names
  const ClipConfig& config() const { return cfg_; }
  // How load() set up the text positions, e.g. "248 positions as stored" or
  // "77 positions stretched to 248 (Long-CLIP, first 20 kept; asked by config.json)".
  const std::string& positions_note() const { return positions_note_; }
  // L2-normalised embeddings (inference, thread-safe).
  Mat embed_images(const std::vector<float>& images, int batch) const;
  Mat embed_texts(const std::vector<std::vector<int32_t>>& tokens) const;

  ImageEncoder visual;
  TextEncoder text;
  Param logit_scale;  // () init log(1/0.07)

 private:
  ClipConfig cfg_;
  std::string positions_note_;
};

}  // namespace olivia::model
