// LiDAR encoder of the TPN (model/src/tpn_lidar.cpp): voxelisation, residual
// block and encoder gradients by central differences.
#include <gtest/gtest.h>

#include "grad_check.hpp"
#include "olivia/model/tpn.hpp"

namespace om = olivia::model;
using olivia::test::grad_matches;
using olivia::test::numeric_grad;
using olivia::test::random_mat;
using olivia::test::weighted_sum;
using om::Mat;

TEST(Voxelize, CellStatistics) {
  om::TpnConfig c;
  c.bev_cells = 4;
  c.bev_range = 2.0f;  // cells of 1 m over [-2, 2)
  om::PointCloud pc = {{0.5f, 0.5f, 0.2f}, {0.6f, 0.4f, 1.0f}, {-1.5f, 1.5f, 0.5f},
                       {5.0f, 0.0f, 0.3f} /* outside */, {0.5f, 0.5f, 3.0f} /* above z_max */};
  const Mat f = om::voxelize_bev({&pc}, c);
  ASSERT_EQ(f.rows(), 16);
  ASSERT_EQ(f.cols(), 4);
  const int cell = 2 * 4 + 2;  // gy = 2 (y in [0,1)), gx = 2 (x in [0,1))
  EXPECT_NEAR(f(cell, 0), std::log1p(2.0f), 1e-6);
  EXPECT_NEAR(f(cell, 1), 0.6f, 1e-6);
  EXPECT_NEAR(f(cell, 2), 1.0f, 1e-6);
  EXPECT_NEAR(f(cell, 3), 0.2f, 1e-6);
  const int other = 3 * 4 + 0;  // y 1.5 -> gy 3, x -1.5 -> gx 0
  EXPECT_NEAR(f(other, 0), std::log1p(1.0f), 1e-6);
  EXPECT_EQ((f.col(0).array() > 0).count(), 2);  // the outside and too-high points are dropped
  // An empty cloud gives zeros; a batch stacks samples.
  om::PointCloud empty;
  const Mat g = om::voxelize_bev({&empty, &pc}, c);
  EXPECT_EQ(g.topRows(16).cwiseAbs().sum(), 0.0f);
  EXPECT_TRUE(g.bottomRows(16).isApprox(f));
}

TEST(ResidualBlock, Gradients) {
  om::ResidualBlock blk(4, 2);
  om::Rng rng(3);
  blk.init(rng);
  const int B = 2, H = 3, W = 3;
  Mat x = random_mat(B * H * W, 4, 5);
  blk.gn1.weight.value = random_mat(1, 4, 6, 0.5f).array() + 1.0f;
  blk.gn2.bias.value = random_mat(1, 4, 7, 0.3f);
  const Mat R = random_mat(B * H * W, 4, 8);
  auto f = [&] { return weighted_sum(blk.forward(x, B, H, W, nullptr), R); };
  om::ResidualBlock::Cache c;
  blk.forward(x, B, H, W, &c);
  const Mat dx = blk.backward(R, c);
  EXPECT_TRUE(grad_matches(dx, numeric_grad(x, f, 1e-3f), 2e-2));
  om::ParamList ps;
  blk.parameters("b.", ps);
  ASSERT_EQ(ps.size(), 6u);
  EXPECT_EQ(ps[0].name, "b.conv1.weight");
  for (auto& np : ps)
    EXPECT_TRUE(grad_matches(np.param->grad, numeric_grad(np.param->value, f, 1e-3f), 2e-2)) << np.name;
}

TEST(LidarEncoder, GradientsAndShapes) {
  om::TpnConfig c;
  c.bev_cells = 4;
  c.lidar_channels = 4;
  c.lidar_groups = 2;
  c.lidar_blocks = 2;
  c.channels = 6;
  om::LidarEncoder enc(c);
  om::Rng rng(11);
  enc.init(rng);
  const int B = 2;
  const Mat bev = random_mat(B * 16, om::kBevFeatures, 12);
  const Mat y = enc.forward(bev, B, nullptr);
  ASSERT_EQ(y.rows(), B * c.lidar_tokens());
  ASSERT_EQ(y.cols(), 6);
  const Mat R = random_mat(y.rows(), y.cols(), 13);
  auto f = [&] { return weighted_sum(enc.forward(bev, B, nullptr), R); };
  om::LidarEncoder::Cache cache;
  enc.forward(bev, B, &cache);
  enc.backward(R, cache);
  om::ParamList ps;
  enc.parameters("tpn.lidar.", ps);
  EXPECT_NE(om::find_param(ps, "tpn.lidar.blocks.1.conv2.weight"), nullptr);
  EXPECT_NE(om::find_param(ps, "tpn.lidar.pos_embed"), nullptr);
  for (auto& np : ps)
    EXPECT_TRUE(grad_matches(np.param->grad, numeric_grad(np.param->value, f, 1e-3f), 2e-2)) << np.name;
}
