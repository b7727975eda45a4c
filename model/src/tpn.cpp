// TPN (paper IV-B): config, MHAB layers (Eq. 5-6), TFH (K GRUs), the network, and
// the WTA loss (Eq. 2).
#include "olivia/model/tpn.hpp"

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>

#include "olivia/model/error.hpp"

namespace olivia::model {

void TpnConfig::validate() const {
  std::string problems;
  auto need = [&](bool ok, const char* what) {
    if (!ok) problems += std::string(problems.empty() ? "" : "; ") + what;
  };
  need(embed_dim > 0, "embed_dim must be > 0");
  need(channels > 0 && heads > 0 && channels % heads == 0, "channels must be a multiple of heads");
  need(ffn_hidden > 0 && image_tokens > 0 && goal_hidden > 0, "ffn_hidden, image_tokens, goal_hidden > 0");
  need(bev_cells >= 4 && bev_cells % 2 == 0, "bev_cells must be even and >= 4");
  need(bev_range > 0 && z_max > 0, "bev_range and z_max must be > 0");
  need(lidar_channels > 0 && lidar_groups > 0 && lidar_channels % lidar_groups == 0,
       "lidar_channels must be a multiple of lidar_groups");
  need(lidar_blocks >= 0, "lidar_blocks >= 0");
  need(k >= 1 && horizon >= 1 && dt > 0, "k, horizon >= 1 and dt > 0");
  if (!problems.empty()) throw ModelError(ErrorKind::kInvalidArgument, "TpnConfig: " + problems);
}

void to_json(nlohmann::json& j, const TpnConfig& c) {
  j = {{"embed_dim", c.embed_dim},       {"channels", c.channels},
       {"heads", c.heads},               {"ffn_hidden", c.ffn_hidden},
       {"image_tokens", c.image_tokens}, {"goal_hidden", c.goal_hidden},
       {"bev_cells", c.bev_cells},       {"bev_range", c.bev_range},
       {"z_max", c.z_max},               {"lidar_channels", c.lidar_channels},
       {"lidar_groups", c.lidar_groups}, {"lidar_blocks", c.lidar_blocks},
       {"k", c.k},                       {"horizon", c.horizon},
       {"dt", c.dt},                     {"step_scale", c.step_scale},
       {"parametrisation", "deltas in the frame of pose 0, cumulative sum"}};
}

void from_json(const nlohmann::json& j, TpnConfig& c) {
  const TpnConfig d;
  c.embed_dim = j.value("embed_dim", d.embed_dim);
  c.channels = j.value("channels", d.channels);
  c.heads = j.value("heads", d.heads);
  c.ffn_hidden = j.value("ffn_hidden", d.ffn_hidden);
  c.image_tokens = j.value("image_tokens", d.image_tokens);
  c.goal_hidden = j.value("goal_hidden", d.goal_hidden);
  c.bev_cells = j.value("bev_cells", d.bev_cells);
  c.bev_range = j.value("bev_range", d.bev_range);
  c.z_max = j.value("z_max", d.z_max);
  c.lidar_channels = j.value("lidar_channels", d.lidar_channels);
  c.lidar_groups = j.value("lidar_groups", d.lidar_groups);
  c.lidar_blocks = j.value("lidar_blocks", d.lidar_blocks);
  c.k = j.value("k", d.k);
  c.horizon = j.value("horizon", d.horizon);
  c.dt = j.value("dt", d.dt);
  c.step_scale = j.value("step_scale", d.step_scale);
}

// ---- MHAB layer: Eq. 5-6 (post-LN) --------------------------------------------
MhabLayer::MhabLayer(int channels, int heads, int ffn_hidden)
    : attn(channels, heads), ln1(channels), ln2(channels), ffn1(channels, ffn_hidden),
      ffn2(ffn_hidden, channels) {}

Mat MhabLayer::forward(const Mat& q, const Mat& memory, int batch, Cache* cache) const {
  const AttentionMask none;
  const Mat a = attn.forward_cross(q, memory, batch, none, cache ? &cache->attn : nullptr);
  const Mat q_att = ln1.forward(q + a, cache ? &cache->ln1 : nullptr);          // Eq. 5
  Mat h = ffn1.forward(q_att, cache ? &cache->f1 : nullptr);
  const Mat f = ffn2.forward(relu_forward(h), cache ? &cache->f2 : nullptr);
  Mat out = ln2.forward(q_att + f, cache ? &cache->ln2 : nullptr);              // Eq. 6
  if (cache) cache->h = std::move(h);
  return out;
}

Mat MhabLayer::backward(const Mat& dy, const Cache& cache, Mat* dmemory) {
  const Mat ds2 = ln2.backward(dy, cache.ln2);  // d(q_att + f)
  const Mat dh = relu_backward(ffn2.backward(ds2, cache.f2), cache.h);
  const Mat dq_att = ds2 + ffn1.backward(dh, cache.f1);
  const Mat ds1 = ln1.backward(dq_att, cache.ln1);  // d(q + a)
  Mat dq, dmem;
  attn.backward_cross(ds1, cache.attn, &dq, &dmem);
  if (dmemory) *dmemory = std::move(dmem);
  return ds1 + dq;
}

void MhabLayer::parameters(const std::string& prefix, ParamList& out) {
  attn.parameters(prefix + "attn.", out);
  ln1.parameters(prefix + "ln1.", out);
  ln2.parameters(prefix + "ln2.", out);
  ffn1.parameters(prefix + "ffn1.", out);
  ffn2.parameters(prefix + "ffn2.", out);
}

void MhabLayer::init(Rng& rng) {
  attn.init(rng);
  ffn1.init(rng);
  ffn2.init(rng);
}

// ---- TFH -------------------------------------------------------------------------
namespace {
constexpr int kTfhInput = 2;  // (t / horizon, 1)
Mat tfh_input(int batch, int t, int horizon) {
  Mat x(batch, kTfhInput);
  x.col(0).setConstant(static_cast<float>(t + 1) / static_cast<float>(horizon));
  x.col(1).setOnes();
  return x;
}
}  // namespace

Tfh::Tfh(const TpnConfig& c) : cfg_(c) {
  for (int k = 0; k < c.k; ++k) {
    gru.emplace_back(kTfhInput, c.channels);
    head.emplace_back(c.channels, 3);
  }
}

std::vector<Mat> Tfh::forward(const Mat& q, Cache* cache) const {
  const int b = static_cast<int>(q.rows()), hz = cfg_.horizon, p = cfg_.poses();
  std::vector<Mat> xs;
  for (int t = 0; t < hz; ++t) xs.push_back(tfh_input(b, t, hz));
  if (cache) {
    cache->gru.assign(gru.size(), {});
    cache->head.assign(gru.size(), {});
    cache->batch = b;
  }
  std::vector<Mat> out;
  for (std::size_t k = 0; k < gru.size(); ++k) {
    const std::vector<Mat> hs = gru[k].forward(xs, q, cache ? &cache->gru[k] : nullptr);
    Mat stacked(static_cast<Eigen::Index>(hz) * b, q.cols());  // row t*B + b
    for (int t = 0; t < hz; ++t) stacked.middleRows(static_cast<Eigen::Index>(t) * b, b) = hs[t];
    const Mat d = head[k].forward(stacked, cache ? &cache->head[k] : nullptr);
    Mat traj = Mat::Zero(b, 3 * p);
    for (int t = 0; t < hz; ++t)
      traj.middleCols(3 * (t + 1), 3) =
          traj.middleCols(3 * t, 3) + cfg_.step_scale * d.middleRows(static_cast<Eigen::Index>(t) * b, b);
    out.push_back(std::move(traj));
  }
  return out;
}

Mat Tfh::backward(const std::vector<Mat>& dtraj, const Cache& cache) {
  const int b = cache.batch, hz = cfg_.horizon;
  Mat dq = Mat::Zero(b, cfg_.channels);
  for (std::size_t k = 0; k < gru.size(); ++k) {
    // pose_t = sum_{s<=t} step_scale * d_s  =>  dd_s = step_scale * sum_{t>=s} dpose_t
    Mat dd(static_cast<Eigen::Index>(hz) * b, 3);
    Mat acc = Mat::Zero(b, 3);
    for (int t = hz - 1; t >= 0; --t) {
      acc += dtraj[k].middleCols(3 * (t + 1), 3);
      dd.middleRows(static_cast<Eigen::Index>(t) * b, b) = cfg_.step_scale * acc;
    }
    const Mat dstack = head[k].backward(dd, cache.head[k]);
    std::vector<Mat> dys(hz);
    for (int t = 0; t < hz; ++t) dys[t] = dstack.middleRows(static_cast<Eigen::Index>(t) * b, b);
    dq += gru[k].backward(dys, cache.gru[k], nullptr);
  }
  return dq;
}

void Tfh::parameters(const std::string& prefix, ParamList& out) {
  for (std::size_t k = 0; k < gru.size(); ++k) gru[k].parameters(prefix + "gru." + std::to_string(k) + ".", out);
  for (std::size_t k = 0; k < head.size(); ++k)
    head[k].parameters(prefix + "head." + std::to_string(k) + ".", out);
}

void Tfh::init(Rng& rng) {
  for (auto& g : gru) g.init(rng);
  for (auto& h : head) h.init(rng);
}

// ---- TPN -------------------------------------------------------------------------
Tpn::Tpn(const TpnConfig& c)
    : lidar(c),
      img_proj(c.embed_dim, c.image_tokens * c.channels),
      goal_ffn(kGoalFeatures, c.goal_hidden),
      goal_proj(c.goal_hidden, c.channels),
      query({1, c.channels}),
      mhab{MhabLayer(c.channels, c.heads, c.ffn_hidden), MhabLayer(c.channels, c.heads, c.ffn_hidden),
           MhabLayer(c.channels, c.heads, c.ffn_hidden)},
      tfh(c),
      cfg_(c) {
  c.validate();
}

TpnOutput Tpn::forward(const Mat& image_emb, const Mat& bev, const Mat& goal_feat, int batch,
                       const TpnInputMask& mask, Cache* cache) const {
  const int c = cfg_.channels;
  if (image_emb.rows() != batch || image_emb.cols() != cfg_.embed_dim)
    throw ModelError(ErrorKind::kInvalidArgument, "tpn: image embedding must be (B, embed_dim)");
  if (bev.rows() != static_cast<Eigen::Index>(batch) * cfg_.bev_cells * cfg_.bev_cells ||
      bev.cols() != kBevFeatures)
    throw ModelError(ErrorKind::kInvalidArgument, "tpn: BEV grid has the wrong shape");
  if (goal_feat.rows() != batch || goal_feat.cols() != kGoalFeatures)
    throw ModelError(ErrorKind::kInvalidArgument, "tpn: goal features must be (B, 5)");
  if (cache) cache->batch = batch;
  // E_I tokens: (B, T*C) reinterpreted row-major as (B*T, C).
  const Mat img_in = mask.zero_image ? Mat::Zero(batch, cfg_.embed_dim) : image_emb;
  Mat ei = img_proj.forward(img_in, cache ? &cache->img_proj : nullptr);
  ei.resize(static_cast<Eigen::Index>(batch) * cfg_.image_tokens, c);
  const Mat el = lidar.forward(mask.zero_lidar ? Mat::Zero(bev.rows(), bev.cols()) : bev, batch,
                               cache ? &cache->lidar : nullptr);
  Mat gh = goal_ffn.forward(mask.zero_goal ? Mat::Zero(batch, kGoalFeatures) : goal_feat,
                            cache ? &cache->goal_ffn : nullptr);
  const Mat eg = goal_proj.forward(relu_forward(gh), cache ? &cache->goal_proj : nullptr);
  if (cache) cache->goal_h = std::move(gh);
  Mat q = query.value.replicate(batch, 1);  // Q^(0)
  q = mhab[0].forward(q, ei, batch, cache ? &cache->mhab[0] : nullptr);
  q = mhab[1].forward(q, el, batch, cache ? &cache->mhab[1] : nullptr);
  q = mhab[2].forward(q, eg, batch, cache ? &cache->mhab[2] : nullptr);
  TpnOutput out;
  out.trajectories = tfh.forward(q, cache ? &cache->tfh : nullptr);
  return out;
}

void Tpn::backward(const std::vector<Mat>& dtraj, const Cache& cache) {
  const int b = cache.batch;
  Mat dq = tfh.backward(dtraj, cache.tfh);
  Mat deg, del, dei;
  dq = mhab[2].backward(dq, cache.mhab[2], &deg);
  dq = mhab[1].backward(dq, cache.mhab[1], &del);
  dq = mhab[0].backward(dq, cache.mhab[0], &dei);
  if (query.requires_grad) query.grad += dq.colwise().sum();
  const Mat dgh = relu_backward(goal_proj.backward(deg, cache.goal_proj), cache.goal_h);
  goal_ffn.backward(dgh, cache.goal_ffn, false);
  lidar.backward(del, cache.lidar);
  dei.resize(b, static_cast<Eigen::Index>(cfg_.image_tokens) * cfg_.channels);
  img_proj.backward(dei, cache.img_proj, false);
}

void Tpn::parameters(ParamList& out) {
  lidar.parameters("tpn.lidar.", out);
  img_proj.parameters("tpn.img_proj.", out);
  goal_ffn.parameters("tpn.goal_ffn.", out);
  goal_proj.parameters("tpn.goal_proj.", out);
  out.push_back({"tpn.query", &query});
  static const char* names[3] = {"tpn.mhab.image.", "tpn.mhab.lidar.", "tpn.mhab.goal."};
  for (int i = 0; i < 3; ++i) mhab[i].parameters(names[i], out);
  tfh.parameters("tpn.tfh.", out);
}

void Tpn::init(Rng& rng) {
  lidar.init(rng);
  img_proj.init(rng);
  goal_ffn.init(rng);
  goal_proj.init(rng);
  init_normal(query, 1.0f, rng);
  for (auto& m : mhab) m.init(rng);
  tfh.init(rng);
}

// ---- WTA loss (Eq. 2) ---------------------------------------------------------------
double mean_xy_distance(const float* a, const float* b, int poses) {
  double s = 0;
  for (int t = 1; t < poses; ++t) s += std::hypot(a[3 * t] - b[3 * t], a[3 * t + 1] - b[3 * t + 1]);
  return s / std::max(1, poses - 1);
}

WtaResult wta_loss(const std::vector<Mat>& traj, const Mat& expert, float heading_weight) {
  if (traj.empty()) throw ModelError(ErrorKind::kInvalidArgument, "wta_loss: no trajectories");
  const int b = static_cast<int>(expert.rows()), cols = static_cast<int>(expert.cols()), p = cols / 3;
  for (const Mat& t : traj)
    if (t.rows() != b || t.cols() != cols)
      throw ModelError(ErrorKind::kInvalidArgument, "wta_loss: trajectory shapes differ from the expert's");
  WtaResult r;
  r.winners.assign(b, 0);
  r.dtraj.assign(traj.size(), Mat::Zero(b, cols));
  const double n = static_cast<double>(p - 1);
  for (int i = 0; i < b; ++i) {
    double best = std::numeric_limits<double>::infinity();
    for (std::size_t k = 0; k < traj.size(); ++k) {
      const double d = mean_xy_distance(traj[k].row(i).data(), expert.row(i).data(), p);
      if (d < best) {
        best = d;
        r.winners[i] = static_cast<int>(k);
      }
    }
    const Mat& w = traj[r.winners[i]];
    Mat& dw = r.dtraj[r.winners[i]];
    double li = 0;
    for (int t = 1; t < p; ++t) {
      const double dx = w(i, 3 * t) - expert(i, 3 * t), dy = w(i, 3 * t + 1) - expert(i, 3 * t + 1);
      const double dphi = w(i, 3 * t + 2) - expert(i, 3 * t + 2);
      li += (dx * dx + dy * dy) / n + heading_weight * (1.0 - std::cos(dphi)) / n;
      dw(i, 3 * t) = static_cast<float>(2.0 * dx / n / b);
      dw(i, 3 * t + 1) = static_cast<float>(2.0 * dy / n / b);
      dw(i, 3 * t + 2) = static_cast<float>(heading_weight * std::sin(dphi) / n / b);
    }
    r.loss += li / b;
  }
  return r;
}

}  // namespace olivia::model
