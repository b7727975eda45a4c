// TPN spatial context encoder backbone (paper IV-B, SCEB): LiDAR voxelisation to
// a BEV pillar grid, the residual blocks and the LiDAR encoder; goal features.
#include <algorithm>
#include <cmath>
#include <limits>

#include "olivia/model/error.hpp"
#include "olivia/model/tpn.hpp"

namespace olivia::model {

Mat voxelize_bev(const std::vector<const PointCloud*>& clouds, const TpnConfig& c) {
  const int g = c.bev_cells;
  const int b = static_cast<int>(clouds.size());
  Mat out = Mat::Zero(static_cast<Eigen::Index>(b) * g * g, kBevFeatures);
  const float cell = 2.0f * c.bev_range / static_cast<float>(g);
  std::vector<int> count(static_cast<std::size_t>(g) * g);
  std::vector<float> sum(count.size()), zmax(count.size()), zmin(count.size());
  for (int s = 0; s < b; ++s) {
    std::fill(count.begin(), count.end(), 0);
    std::fill(sum.begin(), sum.end(), 0.0f);
    std::fill(zmax.begin(), zmax.end(), -std::numeric_limits<float>::infinity());
    std::fill(zmin.begin(), zmin.end(), std::numeric_limits<float>::infinity());
    if (clouds[s]) {
      for (const Point3f& p : *clouds[s]) {
        if (!(p[2] <= c.z_max)) continue;
        const float fx = (p[0] + c.bev_range) / cell, fy = (p[1] + c.bev_range) / cell;
        if (!(fx >= 0 && fy >= 0 && fx < g && fy < g)) continue;
        const std::size_t i = static_cast<std::size_t>(static_cast<int>(fy)) * g + static_cast<int>(fx);
        ++count[i];
        sum[i] += p[2];
        zmax[i] = std::max(zmax[i], p[2]);
        zmin[i] = std::min(zmin[i], p[2]);
      }
    }
    for (std::size_t i = 0; i < count.size(); ++i) {
      if (count[i] == 0) continue;
      const Eigen::Index r = static_cast<Eigen::Index>(s) * g * g + static_cast<Eigen::Index>(i);
      out(r, 0) = std::log1p(static_cast<float>(count[i]));
      out(r, 1) = sum[i] / static_cast<float>(count[i]);
      out(r, 2) = zmax[i];
      out(r, 3) = zmin[i];
    }
  }
  return out;
}

// ---- residual block ----------------------------------------------------------
ResidualBlock::ResidualBlock(int channels, int groups)
    : conv1(channels, channels, 3, 1, 1, false), conv2(channels, channels, 3, 1, 1, false),
      gn1(groups, channels), gn2(groups, channels) {}

Mat ResidualBlock::forward(const Mat& x, int batch, int height, int width, Cache* cache) const {
  Conv2d::Cache* c1 = cache ? &cache->c1 : nullptr;
  Conv2d::Cache* c2 = cache ? &cache->c2 : nullptr;
  Mat a1 = gn1.forward(conv1.forward(x, batch, height, width, c1), batch, cache ? &cache->g1 : nullptr);
  const Mat h = relu_forward(a1);
  Mat pre = x + gn2.forward(conv2.forward(h, batch, height, width, c2), batch,
                            cache ? &cache->g2 : nullptr);
  Mat y = relu_forward(pre);
  if (cache) {
    cache->a1 = std::move(a1);
    cache->pre = std::move(pre);
    cache->batch = batch;
    cache->height = height;
    cache->width = width;
  }
  return y;
}

Mat ResidualBlock::backward(const Mat& dy, const Cache& cache) {
  const Mat dpre = relu_backward(dy, cache.pre);
  const Mat dh = conv2.backward(gn2.backward(dpre, cache.batch, cache.g2), cache.c2);
  const Mat da1 = relu_backward(dh, cache.a1);
  Mat dx = conv1.backward(gn1.backward(da1, cache.batch, cache.g1), cache.c1);
  dx += dpre;
  return dx;
}

void ResidualBlock::parameters(const std::string& prefix, ParamList& out) {
  conv1.parameters(prefix + "conv1.", out);
  gn1.parameters(prefix + "gn1.", out);
  conv2.parameters(prefix + "conv2.", out);
  gn2.parameters(prefix + "gn2.", out);
}

void ResidualBlock::init(Rng& rng) {
  conv1.init(rng);
  conv2.init(rng);
}

// ---- LiDAR encoder -------------------------------------------------------------
LidarEncoder::LidarEncoder(const TpnConfig& c)
    : stem(kBevFeatures, c.lidar_channels, 3, 2, 1, true),
      proj(c.lidar_channels, c.channels),
      pos_embed({c.lidar_tokens(), c.channels}),
      cfg_(c) {
  for (int i = 0; i < c.lidar_blocks; ++i) blocks.emplace_back(c.lidar_channels, c.lidar_groups);
}

Mat LidarEncoder::forward(const Mat& bev, int batch, Cache* cache) const {
  const int g = cfg_.bev_cells, t = cfg_.tokens_per_side();
  Mat s = stem.forward(bev, batch, g, g, cache ? &cache->stem : nullptr);
  Mat x = relu_forward(s);
  if (cache) {
    cache->stem_out = std::move(s);
    cache->blocks.resize(blocks.size());
    cache->batch = batch;
  }
  for (std::size_t i = 0; i < blocks.size(); ++i)
    x = blocks[i].forward(x, batch, t, t, cache ? &cache->blocks[i] : nullptr);
  Mat tokens = proj.forward(x, cache ? &cache->proj : nullptr);
  const int n = cfg_.lidar_tokens();
  for (int b = 0; b < batch; ++b) tokens.middleRows(static_cast<Eigen::Index>(b) * n, n) += pos_embed.value;
  return tokens;
}

void LidarEncoder::backward(const Mat& dtokens, const Cache& cache) {
  const int n = cfg_.lidar_tokens();
  if (pos_embed.requires_grad)
    for (int b = 0; b < cache.batch; ++b)
      pos_embed.grad += dtokens.middleRows(static_cast<Eigen::Index>(b) * n, n);
  Mat dx = proj.backward(dtokens, cache.proj);
  for (std::size_t i = blocks.size(); i-- > 0;) dx = blocks[i].backward(dx, cache.blocks[i]);
  stem.backward(relu_backward(dx, cache.stem_out), cache.stem, false);
}

void LidarEncoder::parameters(const std::string& prefix, ParamList& out) {
  stem.parameters(prefix + "stem.", out);
  for (std::size_t i = 0; i < blocks.size(); ++i)
    blocks[i].parameters(prefix + "blocks." + std::to_string(i) + ".", out);
  proj.parameters(prefix + "proj.", out);
  out.push_back({prefix + "pos_embed", &pos_embed});
}

void LidarEncoder::init(Rng& rng) {
  stem.init(rng);
  for (auto& b : blocks) b.init(rng);
  proj.init(rng);
  init_normal(pos_embed, 0.02f, rng);
}

Mat goal_features(const std::vector<std::array<float, 3>>& goals) {
  Mat f(static_cast<Eigen::Index>(goals.size()), kGoalFeatures);
  for (std::size_t i = 0; i < goals.size(); ++i) {
    const auto& g = goals[i];
    const auto r = static_cast<Eigen::Index>(i);
    f(r, 0) = g[0] / 5.0f;
    f(r, 1) = g[1] / 5.0f;
    f(r, 2) = std::cos(g[2]);
    f(r, 3) = std::sin(g[2]);
    f(r, 4) = std::hypot(g[0], g[1]) / 5.0f;
  }
  return f;
}

}  // namespace olivia::model
