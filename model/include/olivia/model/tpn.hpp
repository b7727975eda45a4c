// Trajectory Planning Network (paper IV-B): SCEB (LiDAR encoder, goal encoder),
// MHAB (Eq. 5-6) and TFH (K GRUs), plus the WTA loss (Eq. 2).
//
// Shapes (legend in model/README.md): B batch, C = 128 common width, D = CLIP
// embed_dim, S memory tokens, G = BEV cells per side, K = 5 trajectories,
// P = 11 poses (pose 0 is the current pose, (0, 0, 0)).
//
// Trajectory parametrisation (TFH): every GRU step t = 1..10 emits a delta
// (dx, dy, dphi) = step_scale * head(h_t), expressed in the robot frame of the
// CURRENT pose (x forward, y left, phi counter-clockwise); poses are the running
// sums, pose_t = pose_{t-1} + delta_t. A trajectory is a (B, 3 * P) matrix laid
// out [x0 y0 phi0 x1 y1 phi1 ...] with pose 0 = 0.
//
// Tensor names (all under "tpn."): see model/README.md "TPN and TSM tensors".
// Thread safety: forward with cache == nullptr is const inference (no shared
// scratch); training uses caller-owned caches.
#pragma once

#include <array>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "olivia/model/layers.hpp"
#include "olivia/model/lidar_io.hpp"
#include "olivia/model/tensor.hpp"

namespace olivia::model {

struct TpnConfig {
  int embed_dim = 128;      // D, the width of E_I (CLIP embed_dim)
  int channels = 128;       // C, the common width of the MHAB (paper: 128)
  int heads = 32;           // MHAB heads (paper: 32)
  int ffn_hidden = 256;     // hidden width of the MHAB FFN (Eq. 6)
  int image_tokens = 4;     // E_I is projected to this many C-wide tokens
  int goal_hidden = 64;     // width of E_G (goal FFN + ReLU)
  // LiDAR BEV grid: G x G cells over x, y in [-bev_range, bev_range] m.
  int bev_cells = 32;
  float bev_range = 8.0f;
  float z_max = 2.0f;       // points above this (m) are ignored
  int lidar_channels = 16;  // residual block width
  int lidar_groups = 4;     // GroupNorm groups
  int lidar_blocks = 5;     // paper: five residual blocks
  // TFH
  int k = 5;                // number of trajectories (paper: K = N_GRU = 5)
  int horizon = 10;         // future poses
  float dt = 0.4f;          // s between poses
  float step_scale = 0.5f;  // delta = step_scale * head output
  void validate() const;    // throws ModelError listing every problem
  int tokens_per_side() const { return bev_cells / 2; }  // after the stride-2 stem
  int lidar_tokens() const { return tokens_per_side() * tokens_per_side(); }
  int poses() const { return horizon + 1; }
};
void to_json(nlohmann::json& j, const TpnConfig& c);
void from_json(const nlohmann::json& j, TpnConfig& c);

// ---- LiDAR voxelisation: per-cell statistics of a BEV pillar grid ----------
// Features per cell (channels-last, row (b*G + gy)*G + gx, gx along +x forward,
// gy along +y left): log1p(count), mean z, max z, min z (zeros for empty cells).
// Points outside the grid or above z_max are ignored. Output (B*G*G, 4).
inline constexpr int kBevFeatures = 4;
Mat voxelize_bev(const std::vector<const PointCloud*>& clouds, const TpnConfig& config);

// One residual block (He et al.): y = ReLU(x + GN(conv2(ReLU(GN(conv1(x)))))),
// 3x3 convs, padding 1, no bias. Names conv1.weight, gn1.{weight,bias}, conv2.weight,
// gn2.{weight,bias}. x (B*H*W, C) -> (B*H*W, C).
class ResidualBlock {
 public:
  ResidualBlock() = default;
  ResidualBlock(int channels, int groups);
  struct Cache {
    Conv2d::Cache c1, c2;
    GroupNorm::Cache g1, g2;
    Mat a1;    // GN1 output (pre-ReLU)
    Mat pre;   // x + GN2 output (pre-ReLU)
    int batch = 0, height = 0, width = 0;
  };
  Mat forward(const Mat& x, int batch, int height, int width, Cache* cache) const;
  Mat backward(const Mat& dy, const Cache& cache);
  void parameters(const std::string& prefix, ParamList& out);
  void init(Rng& rng);
  Conv2d conv1, conv2;
  GroupNorm gn1, gn2;
};

// LiDAR encoder: BEV features -> stem conv 3x3 stride 2 + ReLU -> residual blocks
// -> tokens (B*S, lidar_channels) -> proj to C + learned positional embedding ->
// E_L (B*S, C), S = (G/2)^2. Names stem.weight, stem.bias, blocks.N.*, proj.*, pos_embed.
class LidarEncoder {
 public:
  LidarEncoder() = default;
  explicit LidarEncoder(const TpnConfig& c);
  struct Cache {
    Conv2d::Cache stem;
    Mat stem_out;  // pre-ReLU
    std::vector<ResidualBlock::Cache> blocks;
    Linear::Cache proj;
    int batch = 0;
  };
  Mat forward(const Mat& bev, int batch, Cache* cache) const;  // (B*G*G, 4) -> (B*S, C)
  void backward(const Mat& dtokens, const Cache& cache);       // inputs are data: no dx
  void parameters(const std::string& prefix, ParamList& out);
  void init(Rng& rng);
  Conv2d stem;
  std::vector<ResidualBlock> blocks;
  Linear proj;
  Param pos_embed;  // (S, C)
 private:
  TpnConfig cfg_;
};

// Goal features: (x/5, y/5, cos phi, sin phi, |xy|/5), goal in the robot frame.
inline constexpr int kGoalFeatures = 5;
Mat goal_features(const std::vector<std::array<float, 3>>& goals);  // (B, 5)

// One MHAB layer, post-LN exactly as Eq. 5-6:
//   Q_att = LN1(Q + A(Q, M))           (Eq. 5, A = cross-attention on memory M)
//   Q'    = LN2(Q_att + FFN(Q_att))    (Eq. 6, FFN = Linear-ReLU-Linear)
// Names attn.*, ln1.*, ln2.*, ffn1.*, ffn2.*. q (B, C), memory (B*S, C) -> (B, C).
class MhabLayer {
 public:
  MhabLayer() = default;
  MhabLayer(int channels, int heads, int ffn_hidden);
  struct Cache {
    MultiHeadAttention::Cache attn;
    LayerNorm::Cache ln1, ln2;
    Linear::Cache f1, f2;
    Mat h;  // ffn1 pre-activation
  };
  Mat forward(const Mat& q, const Mat& memory, int batch, Cache* cache) const;
  // Returns dq; dmemory filled (overwritten) when non-null.
  Mat backward(const Mat& dy, const Cache& cache, Mat* dmemory);
  void parameters(const std::string& prefix, ParamList& out);
  void init(Rng& rng);
  MultiHeadAttention attn;
  LayerNorm ln1, ln2;
  Linear ffn1, ffn2;
};

// TFH: K GRUs (hidden C), h0 = Q, inputs x_t = (t / horizon, 1); head_k: Linear(C, 3).
// Names gru.K.{weight_ih_l0,...}, head.K.{weight,bias}.
class Tfh {
 public:
  Tfh() = default;
  explicit Tfh(const TpnConfig& c);
  struct Cache {
    std::vector<GRU::Cache> gru;      // K
    std::vector<Linear::Cache> head;  // K (stacked hidden states, (horizon*B, C))
    int batch = 0;
  };
  // q (B, C) -> K trajectories (B, 3P).
  std::vector<Mat> forward(const Mat& q, Cache* cache) const;
  Mat backward(const std::vector<Mat>& dtraj, const Cache& cache);  // -> dq (B, C)
  void parameters(const std::string& prefix, ParamList& out);
  void init(Rng& rng);
  std::vector<GRU> gru;
  std::vector<Linear> head;
 private:
  TpnConfig cfg_;
};

// What the TPN sees. Any input can be zeroed (ablations, recorded in config.json).
struct TpnInputMask {
  bool zero_image = false;  // E_I := 0
  bool zero_lidar = false;  // BEV features := 0
  bool zero_goal = false;   // goal features := 0
};

struct TpnOutput {
  std::vector<Mat> trajectories;  // K matrices (B, 3P)
};

class Tpn {
 public:
  Tpn() = default;
  explicit Tpn(const TpnConfig& c);
  struct Cache {
    LidarEncoder::Cache lidar;
    Linear::Cache img_proj, goal_ffn, goal_proj;
    Mat goal_h;  // goal FFN pre-activation
    std::array<MhabLayer::Cache, 3> mhab;
    Tfh::Cache tfh;
    int batch = 0;
  };
  // image_emb (B, D) (E_I, any normalisation the caller uses consistently: the
  // pipeline passes the L2-normalised embedding), bev (B*G*G, 4), goal_feat (B, 5).
  TpnOutput forward(const Mat& image_emb, const Mat& bev, const Mat& goal_feat, int batch,
                    const TpnInputMask& mask, Cache* cache) const;
  // Accumulates every tpn.* grad from the trajectories' grads.
  void backward(const std::vector<Mat>& dtraj, const Cache& cache);
  void parameters(ParamList& out);  // "tpn.*"
  void init(Rng& rng);
  const TpnConfig& config() const { return cfg_; }

  LidarEncoder lidar;
  Linear img_proj;   // (D) -> image_tokens * C
  Linear goal_ffn;   // 5 -> goal_hidden, ReLU: E_G
  Linear goal_proj;  // goal_hidden -> C
  Param query;       // Q^(0), (1, C)
  std::array<MhabLayer, 3> mhab;  // order: E_I, E_L, E_G
  Tfh tfh;
 private:
  TpnConfig cfg_;
};

// ---- WTA loss (Eq. 2) -------------------------------------------------------
// winner_b = argmin_k mean_{t=1..10} ||xy_k,t - xy_e,t||  (mean xy L2 distance);
// loss_b = mean_t ||xy_w,t - xy_e,t||^2 + heading_weight * mean_t (1 - cos(phi_w,t - phi_e,t));
// loss = mean_b loss_b. Only the winner gets a gradient.
struct WtaResult {
  double loss = 0;
  std::vector<int> winners;  // B
  std::vector<Mat> dtraj;    // K matrices (B, 3P), d loss / d trajectories
};
WtaResult wta_loss(const std::vector<Mat>& trajectories, const Mat& expert,
                   float heading_weight = 0.1f);
// Mean xy L2 distance over poses 1..P-1 between two (3P) rows.
double mean_xy_distance(const float* a, const float* b, int poses);

}  // namespace olivia::model
