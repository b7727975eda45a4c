// TSM (Eq. 7): scores, gradients, and the k* rule of D_TSM.
#include <gtest/gtest.h>

#include "grad_check.hpp"
#include "olivia/model/losses.hpp"
#include "olivia/model/tsm.hpp"

namespace om = olivia::model;
using olivia::test::grad_matches;
using olivia::test::numeric_grad;
using olivia::test::random_mat;
using olivia::test::weighted_sum;
using om::Mat;

TEST(Tsm, Gradients) {
  om::TsmConfig c;
  c.embed_dim = 6;
  c.hidden = 5;
  c.pose_hidden = 4;
  c.k = 3;
  c.poses = 4;
  om::Tsm t(c);
  om::Rng rng(2);
  t.init(rng);
  const int B = 2;
  const Mat te = random_mat(B, 6, 3);
  std::vector<Mat> tr;
  for (int k = 0; k < 3; ++k) tr.push_back(random_mat(B, 12, 4 + k));
  const Mat s = t.forward(te, tr, nullptr);
  ASSERT_EQ(s.rows(), B);
  ASSERT_EQ(s.cols(), 3);
  const std::vector<int> y = {2, 0};
  auto f = [&] { return om::cross_entropy_forward_backward(t.forward(te, tr, nullptr), y, 0.0f, nullptr); };
  om::Tsm::Cache cache;
  Mat ds;
  om::cross_entropy_forward_backward(t.forward(te, tr, &cache), y, 0.0f, &ds);
  t.backward(ds, cache);
  om::ParamList ps;
  t.parameters(ps);
  EXPECT_NE(om::find_param(ps, "tsm.gru.weight_ih_l0"), nullptr);
  EXPECT_NE(om::find_param(ps, "tsm.score2.bias"), nullptr);
  for (auto& np : ps)
    EXPECT_TRUE(grad_matches(np.param->grad, numeric_grad(np.param->value, f, 1e-3f), 2e-2)) << np.name;
}

TEST(Tsm, ScoresDependOnTextAndTrajectory) {
  om::TsmConfig c;
  c.embed_dim = 8;
  om::Tsm t(c);
  om::Rng rng(5);
  t.init(rng);
  std::vector<Mat> tr;
  for (int k = 0; k < 5; ++k) tr.push_back(random_mat(1, 33, 10 + k));
  const Mat a = t.forward(random_mat(1, 8, 1), tr, nullptr), b = t.forward(random_mat(1, 8, 2), tr, nullptr);
  EXPECT_GT((a - b).cwiseAbs().maxCoeff(), 1e-5f);
  EXPECT_GT(std::abs(a(0, 0) - a(0, 1)), 1e-6f);
}

namespace {
std::vector<float> line(float vx, float vy, float turn) {  // 11 poses, dt 0.4
  std::vector<float> t;
  for (int i = 0; i < 11; ++i) t.insert(t.end(), {vx * 0.4f * i, vy * 0.4f * i, turn * i / 10.0f});
  return t;
}
}  // namespace

TEST(KStar, ClassifyAndSelect) {
  EXPECT_EQ(om::classify_trajectory(line(1.0f, 0, 0).data(), 11, 0.4f), 0);      // straight
  EXPECT_EQ(om::classify_trajectory(line(0.0f, 0, 0).data(), 11, 0.4f), 4);      // stop
  EXPECT_EQ(om::classify_trajectory(line(0.5f, 0, 0).data(), 11, 0.4f), 3);      // slow
  EXPECT_EQ(om::classify_trajectory(line(0.9f, 0.2f, 0).data(), 11, 0.4f), 1);   // veer left
  EXPECT_EQ(om::classify_trajectory(line(0.9f, -0.2f, 0).data(), 11, 0.4f), 2);  // veer right
  EXPECT_EQ(om::classify_trajectory(line(0.9f, 0, 1.0f).data(), 11, 0.4f), 5);   // turn left
  // Expert veers right; the closest trajectory (straight) is NOT the matching action.
  const auto expert = line(0.95f, -0.1f, 0);
  const auto straight = line(0.95f, 0, 0), right = line(0.9f, -0.3f, 0), stop = line(0, 0, 0);
  EXPECT_EQ(om::select_k_star({straight.data(), right.data(), stop.data()}, expert.data(), 11, 0.4f), 1);
  // No matching action: the closest overall.
  EXPECT_EQ(om::select_k_star({straight.data(), stop.data()}, expert.data(), 11, 0.4f), 0);
}
