// Multi-head self/cross-attention with masks and LoRA (model/src/attention.cpp).
#include <cmath>

#include <gtest/gtest.h>

#include "grad_check.hpp"
#include "olivia/model/layers.hpp"

namespace om = olivia::model;
using olivia::test::grad_matches;
using olivia::test::numeric_grad;
using olivia::test::random_mat;
using olivia::test::weighted_sum;
using om::Mat;

namespace {
om::MultiHeadAttention make_mha(int c, int heads, uint64_t seed) {
  om::MultiHeadAttention m(c, heads);
  om::Rng rng(seed);
  m.init(rng);
  m.in_proj_bias.value = random_mat(1, 3 * c, seed + 1, 0.1f);
  m.out_proj.bias.value = random_mat(1, c, seed + 2, 0.1f);
  return m;
}

void check_all_param_grads(om::MultiHeadAttention& m, const std::function<double()>& f) {
  om::ParamList ps;
  m.parameters("", ps);
  for (auto& np : ps) EXPECT_TRUE(grad_matches(np.param->grad, numeric_grad(np.param->value, f))) << np.name;
}
}  // namespace

TEST(Attention, SingleHeadMatchesHandComputation) {
  auto m = make_mha(4, 1, 1);
  Mat x = random_mat(3, 4, 2);
  Mat y = m.forward(x, 1, {}, nullptr);
  const Mat& W = m.in_proj_weight.value;
  const Mat& b = m.in_proj_bias.value;
  Mat q = (x * W.topRows(4).transpose()).rowwise() + b.leftCols(4).row(0);
  Mat k = (x * W.middleRows(4, 4).transpose()).rowwise() + b.middleCols(4, 4).row(0);
  Mat v = (x * W.bottomRows(4).transpose()).rowwise() + b.rightCols(4).row(0);
  Mat s = q * k.transpose() / 2.0f;
  Mat p = om::softmax_rows_forward(s);
  Mat ref = ((p * v) * m.out_proj.weight.value.transpose()).rowwise() + m.out_proj.bias.value.row(0);
  EXPECT_LT((y - ref).cwiseAbs().maxCoeff(), 1e-5);
}

TEST(Attention, CausalMaskHidesTheFuture) {
  auto m = make_mha(8, 2, 3);
  Mat x = random_mat(4, 8, 4);
  om::AttentionMask mask;
  mask.causal = true;
  Mat y1 = m.forward(x, 1, mask, nullptr);
  Mat x2 = x;
  x2.row(3) = random_mat(1, 8, 5);  // change the last token only
  Mat y2 = m.forward(x2, 1, mask, nullptr);
  EXPECT_LT((y1.topRows(3) - y2.topRows(3)).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_GT((y1.row(3) - y2.row(3)).cwiseAbs().maxCoeff(), 1e-4);
}

TEST(Attention, SelfAttentionGradientsWithCausalAndPadding) {
  auto m = make_mha(8, 2, 6);
  const int B = 2, T = 3;
  Mat x = random_mat(B * T, 8, 7);
  std::vector<uint8_t> pad = {0, 0, 0, 0, 0, 1};  // sample 1, last key is padding
  om::AttentionMask mask;
  mask.causal = true;
  mask.key_padding = &pad;
  Mat R = random_mat(B * T, 8, 8);
  om::MultiHeadAttention::Cache c;
  m.forward(x, B, mask, &c);
  auto f = [&] { return weighted_sum(m.forward(x, B, mask, nullptr), R); };
  Mat dx = m.backward(R, c);
  EXPECT_TRUE(grad_matches(dx, numeric_grad(x, f)));
  check_all_param_grads(m, f);
}

TEST(Attention, PaddedKeysAreIgnored) {
  auto m = make_mha(8, 2, 9);
  Mat q = random_mat(2, 8, 10), mem = random_mat(3, 8, 11);
  std::vector<uint8_t> pad = {0, 0, 1};
  om::AttentionMask mask;
  mask.key_padding = &pad;
  Mat y1 = m.forward_cross(q, mem, 1, mask, nullptr);
  Mat y2 = m.forward_cross(q, mem.topRows(2), 1, {}, nullptr);
  EXPECT_LT((y1 - y2).cwiseAbs().maxCoeff(), 1e-5);
}

TEST(Attention, CrossAttentionGradients) {
  auto m = make_mha(8, 4, 12);
  const int B = 2;
  Mat q = random_mat(B * 2, 8, 13), mem = random_mat(B * 3, 8, 14);
  Mat R = random_mat(B * 2, 8, 15);
  om::MultiHeadAttention::Cache c;
  m.forward_cross(q, mem, B, {}, &c);
  auto f = [&] { return weighted_sum(m.forward_cross(q, mem, B, {}, nullptr), R); };
  Mat dq, dm;
  m.backward_cross(R, c, &dq, &dm);
  EXPECT_TRUE(grad_matches(dq, numeric_grad(q, f)));
  EXPECT_TRUE(grad_matches(dm, numeric_grad(mem, f)));
  check_all_param_grads(m, f);
}

TEST(Attention, LoraStartsAtBaseAndHasCorrectGradients) {
  auto m = make_mha(8, 2, 16);
  Mat x = random_mat(3, 8, 17);
  Mat y0 = m.forward(x, 1, {}, nullptr);
  om::Rng rng(18);
  m.enable_lora(4, 8.0f, rng);
  EXPECT_LT((m.forward(x, 1, {}, nullptr) - y0).cwiseAbs().maxCoeff(), 1e-6);  // B = 0
  om::ParamList ps;
  m.parameters("", ps);
  ASSERT_EQ(ps.size(), 12u);
  for (auto& np : ps) {
    if (np.name.rfind("lora_", 0) == 0 && np.name.back() == 'B')
      np.param->value = random_mat(np.param->value.rows(), np.param->value.cols(), 19, 0.1f);
    if (np.name.rfind("lora_", 0) != 0) np.param->requires_grad = false;  // frozen base
  }
  Mat R = random_mat(3, 8, 20);
  om::MultiHeadAttention::Cache c;
  m.forward(x, 1, {}, &c);
  auto f = [&] { return weighted_sum(m.forward(x, 1, {}, nullptr), R); };
  m.backward(R, c);
  for (auto& np : ps) {
    if (np.name.rfind("lora_", 0) == 0)
      EXPECT_TRUE(grad_matches(np.param->grad, numeric_grad(np.param->value, f))) << np.name;
    else
      EXPECT_EQ(np.param->grad.cwiseAbs().maxCoeff(), 0.0f) << np.name;
  }
  Mat ya = m.forward(x, 1, {}, nullptr);
  m.merge_lora();
  EXPECT_FALSE(m.has_lora());
  EXPECT_LT((m.forward(x, 1, {}, nullptr) - ya).cwiseAbs().maxCoeff(), 1e-5);
}
