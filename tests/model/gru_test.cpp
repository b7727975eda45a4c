// GRU, PyTorch gate convention (model/src/gru.cpp).
#include <gtest/gtest.h>

#include "grad_check.hpp"
#include "olivia/model/layers.hpp"

namespace om = olivia::model;
using olivia::test::grad_matches;
using olivia::test::numeric_grad;
using olivia::test::random_mat;
using olivia::test::weighted_sum;
using om::Mat;

TEST(GRU, StepMatchesPyTorchEquations) {
  om::GRU g(3, 2);
  om::Rng rng(1);
  g.init(rng);
  Mat x = random_mat(1, 3, 2), h = random_mat(1, 2, 3);
  Mat y = g.step(x, h, nullptr);
  auto sig = [](float v) { return 1.0f / (1.0f + std::exp(-v)); };
  const Mat gi = x * g.weight_ih.value.transpose() + g.bias_ih.value;
  const Mat gh = h * g.weight_hh.value.transpose() + g.bias_hh.value;
  for (int j = 0; j < 2; ++j) {
    const float r = sig(gi(0, j) + gh(0, j));
    const float z = sig(gi(0, 2 + j) + gh(0, 2 + j));
    const float n = std::tanh(gi(0, 4 + j) + r * gh(0, 4 + j));
    EXPECT_NEAR(y(0, j), (1 - z) * n + z * h(0, j), 1e-6);
  }
}

TEST(GRU, SequenceGradients) {
  om::GRU g(3, 4);
  om::Rng rng(4);
  g.init(rng);
  const int B = 2, T = 3;
  std::vector<Mat> xs;
  for (int t = 0; t < T; ++t) xs.push_back(random_mat(B, 3, 10 + t));
  Mat h0 = random_mat(B, 4, 5);
  std::vector<Mat> R;
  for (int t = 0; t < T; ++t) R.push_back(random_mat(B, 4, 20 + t));
  R[1].resize(0, 0);  // no loss on the middle output
  auto f = [&] {
    auto ys = g.forward(xs, h0, nullptr);
    double s = 0;
    for (int t = 0; t < T; ++t)
      if (R[t].size()) s += weighted_sum(ys[t], R[t]);
    return s;
  };
  om::GRU::Cache c;
  g.forward(xs, h0, &c);
  std::vector<Mat> dxs;
  Mat dh0 = g.backward(R, c, &dxs);
  EXPECT_TRUE(grad_matches(dh0, numeric_grad(h0, f)));
  for (int t = 0; t < T; ++t) EXPECT_TRUE(grad_matches(dxs[t], numeric_grad(xs[t], f))) << t;
  om::ParamList ps;
  g.parameters("gru.", ps);
  ASSERT_EQ(ps[0].name, "gru.weight_ih_l0");
  for (auto& np : ps) EXPECT_TRUE(grad_matches(np.param->grad, numeric_grad(np.param->value, f))) << np.name;
}
