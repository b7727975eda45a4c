// Gradient tests of the stateless ops (model/src/ops.cpp).
#include "olivia/model/ops.hpp"

#include <gtest/gtest.h>

#include "grad_check.hpp"
#include "olivia/model/error.hpp"

namespace om = olivia::model;
using olivia::test::grad_matches;
using olivia::test::numeric_grad;
using olivia::test::random_mat;
using olivia::test::weighted_sum;
using om::Mat;

TEST(Linear, ForwardMatchesDefinition) {
  Mat x = random_mat(3, 4, 1), W = random_mat(5, 4, 2), b = random_mat(1, 5, 3);
  Mat y = om::linear_forward(x, W, &b);
  for (int i = 0; i < 3; ++i)
    for (int o = 0; o < 5; ++o) EXPECT_NEAR(y(i, o), x.row(i).dot(W.row(o)) + b(0, o), 1e-5);
  EXPECT_THROW(om::linear_forward(random_mat(3, 3, 1), W, &b), om::ModelError);
}

TEST(Linear, Gradients) {
  Mat x = random_mat(3, 4, 1), W = random_mat(5, 4, 2), b = random_mat(1, 5, 3);
  Mat R = random_mat(3, 5, 4);
  auto f = [&] { return weighted_sum(om::linear_forward(x, W, &b), R); };
  Mat dW = Mat::Zero(5, 4), db = Mat::Zero(1, 5);
  Mat dx = om::linear_backward(R, x, W, &dW, &db);
  EXPECT_TRUE(grad_matches(dx, numeric_grad(x, f)));
  EXPECT_TRUE(grad_matches(dW, numeric_grad(W, f)));
  EXPECT_TRUE(grad_matches(db, numeric_grad(b, f)));
}

TEST(LayerNorm, ForwardNormalises) {
  Mat x = random_mat(4, 16, 5, 3.0f);
  Mat g = Mat::Ones(1, 16), b = Mat::Zero(1, 16);
  Mat y = om::layer_norm_forward(x, g, b, 1e-5f, nullptr);
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(y.row(i).mean(), 0.0, 1e-5);
    EXPECT_NEAR(y.row(i).squaredNorm() / 16.0, 1.0, 1e-3);
  }
}

TEST(LayerNorm, Gradients) {
  Mat x = random_mat(4, 8, 6), g = random_mat(1, 8, 7), b = random_mat(1, 8, 8);
  Mat R = random_mat(4, 8, 9);
  auto f = [&] { return weighted_sum(om::layer_norm_forward(x, g, b, 1e-5f, nullptr), R); };
  om::LayerNormCache c;
  om::layer_norm_forward(x, g, b, 1e-5f, &c);
  Mat dg = Mat::Zero(1, 8), db = Mat::Zero(1, 8);
  Mat dx = om::layer_norm_backward(R, c, g, &dg, &db);
  EXPECT_TRUE(grad_matches(dx, numeric_grad(x, f, 1e-3f)));
  EXPECT_TRUE(grad_matches(dg, numeric_grad(g, f)));
  EXPECT_TRUE(grad_matches(db, numeric_grad(b, f)));
}

TEST(Activations, ValuesAndGradients) {
  Mat x = random_mat(3, 7, 10, 2.0f);
  Mat R = random_mat(3, 7, 11);
  EXPECT_NEAR(om::quick_gelu_forward(Mat::Constant(1, 1, 1.0f))(0, 0), 1.0 / (1.0 + std::exp(-1.702)), 1e-6);
  EXPECT_NEAR(om::gelu_forward(Mat::Constant(1, 1, 1.0f))(0, 0), 0.8413447, 1e-5);
  {
    auto f = [&] { return weighted_sum(om::quick_gelu_forward(x), R); };
    EXPECT_TRUE(grad_matches(om::quick_gelu_backward(R, x), numeric_grad(x, f, 1e-3f)));
  }
  {
    auto f = [&] { return weighted_sum(om::gelu_forward(x), R); };
    EXPECT_TRUE(grad_matches(om::gelu_backward(R, x), numeric_grad(x, f, 1e-3f)));
  }
  {
    // keep inputs away from the kink at 0
    Mat xr = x.unaryExpr([](float v) { return std::abs(v) < 0.05f ? v + 0.2f : v; });
    auto f = [&] { return weighted_sum(om::relu_forward(xr), R); };
    EXPECT_TRUE(grad_matches(om::relu_backward(R, xr), numeric_grad(xr, f, 1e-3f)));
  }
}

TEST(Softmax, RowsSumToOneAndGradient) {
  Mat x = random_mat(4, 6, 12, 2.0f), R = random_mat(4, 6, 13);
  Mat y = om::softmax_rows_forward(x);
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(y.row(i).sum(), 1.0, 1e-6);
  auto f = [&] { return weighted_sum(om::softmax_rows_forward(x), R); };
  EXPECT_TRUE(grad_matches(om::softmax_rows_backward(R, y), numeric_grad(x, f, 1e-3f)));
}

TEST(L2Normalize, UnitRowsAndGradient) {
  Mat x = random_mat(5, 6, 14), R = random_mat(5, 6, 15);
  om::RowVec n;
  Mat y = om::l2_normalize_forward(x, &n);
  for (int i = 0; i < 5; ++i) EXPECT_NEAR(y.row(i).norm(), 1.0, 1e-6);
  auto f = [&] { return weighted_sum(om::l2_normalize_forward(x), R); };
  EXPECT_TRUE(grad_matches(om::l2_normalize_backward(R, y, n), numeric_grad(x, f, 1e-3f)));
}

TEST(CrossEntropy, ValueAndGradientWithLabelSmoothing) {
  Mat x = random_mat(4, 5, 16, 2.0f);
  std::vector<int> t = {0, 3, 2, 4};
  // hand value for one row, no smoothing
  Mat one = x.topRows(1);
  double lse = std::log(one.array().exp().sum());
  EXPECT_NEAR(om::cross_entropy_forward_backward(one, {0}, 0.0f, nullptr), lse - one(0, 0), 1e-5);
  for (float eps : {0.0f, 0.1f}) {
    Mat d;
    om::cross_entropy_forward_backward(x, t, eps, &d);
    auto f = [&] { return om::cross_entropy_forward_backward(x, t, eps, nullptr); };
    EXPECT_TRUE(grad_matches(d, numeric_grad(x, f, 1e-3f))) << "eps " << eps;
  }
  // smoothing changes the loss
  EXPECT_NE(om::cross_entropy_forward_backward(x, t, 0.0f, nullptr),
            om::cross_entropy_forward_backward(x, t, 0.1f, nullptr));
  EXPECT_THROW(om::cross_entropy_forward_backward(x, {0, 1, 2, 9}, 0.0f, nullptr), om::ModelError);
}

TEST(Embedding, LookupAndScatterAdd) {
  Mat table = random_mat(6, 3, 17);
  std::vector<int32_t> ids = {2, 0, 2, 5};
  Mat y = om::embedding_forward(table, ids);
  EXPECT_EQ(y.row(2), table.row(2));
  Mat R = random_mat(4, 3, 18);
  auto f = [&] { return weighted_sum(om::embedding_forward(table, ids), R); };
  Mat dt = Mat::Zero(6, 3);
  om::embedding_backward(R, ids, dt);
  EXPECT_TRUE(grad_matches(dt, numeric_grad(table, f)));
  EXPECT_THROW(om::embedding_forward(table, {6}), om::ModelError);
}
