// MHAB layer of the TPN (Eq. 5-6, post-LN): gradients and the post-LN structure.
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
void randomise_norms(om::MhabLayer& l) {
  l.ln1.weight.value = random_mat(1, l.ln1.weight.value.cols(), 91, 0.3f).array() + 1.0f;
  l.ln2.bias.value = random_mat(1, l.ln2.bias.value.cols(), 92, 0.3f);
}
}  // namespace

TEST(Mhab, Eq5Eq6PostLayerNorm) {
  om::MhabLayer l(8, 4, 16);
  om::Rng rng(1);
  l.init(rng);
  const Mat q = random_mat(3, 8, 2), m = random_mat(3 * 5, 8, 3);
  const Mat y = l.forward(q, m, 3, nullptr);
  // The output is LN2's output: with gamma 1 / beta 0 each row has mean 0, variance 1.
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(y.row(i).mean(), 0.0f, 1e-5);
    EXPECT_NEAR((y.row(i).array() - y.row(i).mean()).square().mean(), 1.0f, 1e-3);
  }
  // Recompute Eq. 5-6 from the parts.
  const Mat a = l.attn.forward_cross(q, m, 3, {}, nullptr);
  const Mat qa = l.ln1.forward(q + a, nullptr);
  const Mat f = l.ffn2.forward(om::relu_forward(l.ffn1.forward(qa, nullptr)), nullptr);
  EXPECT_TRUE(y.isApprox(l.ln2.forward(qa + f, nullptr), 1e-5f));
}

TEST(Mhab, Gradients) {
  om::MhabLayer l(8, 4, 12);
  om::Rng rng(5);
  l.init(rng);
  randomise_norms(l);
  const int B = 2, S = 3;
  Mat q = random_mat(B, 8, 6), m = random_mat(B * S, 8, 7);
  const Mat R = random_mat(B, 8, 8);
  auto f = [&] { return weighted_sum(l.forward(q, m, B, nullptr), R); };
  om::MhabLayer::Cache c;
  l.forward(q, m, B, &c);
  Mat dm;
  const Mat dq = l.backward(R, c, &dm);
  EXPECT_TRUE(grad_matches(dq, numeric_grad(q, f, 1e-3f), 2e-2));
  EXPECT_TRUE(grad_matches(dm, numeric_grad(m, f, 1e-3f), 2e-2));
  om::ParamList ps;
  l.parameters("tpn.mhab.image.", ps);
  EXPECT_NE(om::find_param(ps, "tpn.mhab.image.attn.in_proj_weight"), nullptr);
  for (auto& np : ps)
    EXPECT_TRUE(grad_matches(np.param->grad, numeric_grad(np.param->value, f, 1e-3f), 2e-2)) << np.name;
}

TEST(Mhab, ThirtyTwoHeads) {
  om::MhabLayer l(32, 32, 16);
  om::Rng rng(9);
  l.init(rng);
  const int B = 2, S = 4;
  Mat q = random_mat(B, 32, 10), m = random_mat(B * S, 32, 11);
  const Mat R = random_mat(B, 32, 12);
  auto f = [&] { return weighted_sum(l.forward(q, m, B, nullptr), R); };
  om::MhabLayer::Cache c;
  l.forward(q, m, B, &c);
  Mat dm;
  const Mat dq = l.backward(R, c, &dm);
  EXPECT_TRUE(grad_matches(dq, numeric_grad(q, f, 1e-3f), 2e-2));
  EXPECT_TRUE(grad_matches(dm, numeric_grad(m, f, 1e-3f), 2e-2));
}
