// TFH (K GRU decoders) of the TPN: parametrisation and gradients.
#include <gtest/gtest.h>

#include "grad_check.hpp"
#include "olivia/model/tpn.hpp"

namespace om = olivia::model;
using olivia::test::grad_matches;
using olivia::test::numeric_grad;
using olivia::test::random_mat;
using olivia::test::weighted_sum;
using om::Mat;

namespace {
om::TpnConfig small() {
  om::TpnConfig c;
  c.channels = 6;
  c.k = 3;
  c.horizon = 4;
  return c;
}
double total(const std::vector<Mat>& ys, const std::vector<Mat>& R) {
  double s = 0;
  for (std::size_t k = 0; k < ys.size(); ++k) s += weighted_sum(ys[k], R[k]);
  return s;
}
}  // namespace

TEST(Tfh, PosesAreCumulativeDeltas) {
  const om::TpnConfig c = small();
  om::Tfh t(c);
  om::Rng rng(1);
  t.init(rng);
  const Mat q = random_mat(2, 6, 2);
  const auto ys = t.forward(q, nullptr);
  ASSERT_EQ(ys.size(), 3u);
  for (const Mat& y : ys) {
    ASSERT_EQ(y.cols(), 3 * 5);
    EXPECT_EQ(y.leftCols(3).cwiseAbs().sum(), 0.0f);  // pose 0 is the origin
  }
  // Distinct GRUs give distinct trajectories.
  EXPECT_GT((ys[0] - ys[1]).cwiseAbs().maxCoeff(), 1e-4f);
}

TEST(Tfh, Gradients) {
  const om::TpnConfig c = small();
  om::Tfh t(c);
  om::Rng rng(3);
  t.init(rng);
  Mat q = random_mat(2, 6, 4);
  std::vector<Mat> R;
  for (int k = 0; k < 3; ++k) R.push_back(random_mat(2, 15, 10 + k));
  auto f = [&] { return total(t.forward(q, nullptr), R); };
  om::Tfh::Cache cache;
  t.forward(q, &cache);
  const Mat dq = t.backward(R, cache);
  EXPECT_TRUE(grad_matches(dq, numeric_grad(q, f, 1e-3f), 1e-2));
  om::ParamList ps;
  t.parameters("tpn.tfh.", ps);
  EXPECT_NE(om::find_param(ps, "tpn.tfh.gru.2.weight_hh_l0"), nullptr);
  EXPECT_NE(om::find_param(ps, "tpn.tfh.head.0.weight"), nullptr);
  for (auto& np : ps)
    EXPECT_TRUE(grad_matches(np.param->grad, numeric_grad(np.param->value, f, 1e-3f), 1e-2)) << np.name;
}
