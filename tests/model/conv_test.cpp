// conv2d (patch embedding and 3x3 pad-1) and group norm (model/src/conv.cpp).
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
// Direct (non-im2col) reference convolution on channels-last input.
Mat reference_conv(const Mat& x, const Mat& W, const Mat& b, const om::Conv2dShape& s) {
  const int ho = s.out_height(), wo = s.out_width(), k = s.kernel;
  Mat y = Mat::Zero(s.batch * ho * wo, s.out_channels);
  for (int n = 0; n < s.batch; ++n)
    for (int oy = 0; oy < ho; ++oy)
      for (int ox = 0; ox < wo; ++ox)
        for (int o = 0; o < s.out_channels; ++o) {
          double acc = b.size() ? b(0, o) : 0.0;
          for (int c = 0; c < s.in_channels; ++c)
            for (int ky = 0; ky < k; ++ky)
              for (int kx = 0; kx < k; ++kx) {
                const int iy = oy * s.stride - s.padding + ky, ix = ox * s.stride - s.padding + kx;
                if (iy < 0 || ix < 0 || iy >= s.height || ix >= s.width) continue;
                acc += W(o, (c * k + ky) * k + kx) * x((n * s.height + iy) * s.width + ix, c);
              }
          y((n * ho + oy) * wo + ox, o) = static_cast<float>(acc);
        }
  return y;
}

void check_conv(int k, int stride, int pad, bool bias) {
  om::Conv2d conv(3, 4, k, stride, pad, bias);
  om::Rng rng(1);
  conv.init(rng);
  const int B = 2, H = 6, W = 6;
  Mat x = random_mat(B * H * W, 3, 2);
  om::Conv2d::Cache cache;
  Mat y = conv.forward(x, B, H, W, &cache);
  Mat ref = reference_conv(x, conv.weight.value, bias ? conv.bias.value : Mat(), cache.shape);
  ASSERT_EQ(y.rows(), ref.rows());
  EXPECT_LT((y - ref).cwiseAbs().maxCoeff(), 1e-5);
  Mat R = random_mat(y.rows(), y.cols(), 3);
  auto f = [&] { return weighted_sum(conv.forward(x, B, H, W, nullptr), R); };
  Mat dx = conv.backward(R, cache);
  EXPECT_TRUE(grad_matches(dx, numeric_grad(x, f)));
  EXPECT_TRUE(grad_matches(conv.weight.grad, numeric_grad(conv.weight.value, f)));
  if (bias) {
    EXPECT_TRUE(grad_matches(conv.bias.grad, numeric_grad(conv.bias.value, f)));
  }
}
}  // namespace

TEST(Conv2d, PatchEmbeddingStrideEqualsKernel) { check_conv(3, 3, 0, false); }
TEST(Conv2d, ThreeByThreePaddingOne) { check_conv(3, 1, 1, true); }
TEST(Conv2d, StrideTwo) { check_conv(3, 2, 1, true); }

TEST(Conv2d, NchwToChannelsLast) {
  std::vector<float> img(2 * 3 * 2 * 2);
  for (size_t i = 0; i < img.size(); ++i) img[i] = static_cast<float>(i);
  Mat x = om::nchw_to_channels_last(img.data(), 2, 3, 2, 2);
  // sample 1, channel 2, pixel (1, 0) = index ((1*3 + 2)*2 + 1)*2 + 0
  EXPECT_EQ(x((1 * 2 + 1) * 2 + 0, 2), static_cast<float>(((1 * 3 + 2) * 2 + 1) * 2 + 0));
}

TEST(GroupNorm, NormalisesGroupsAndGradients) {
  om::GroupNorm gn(2, 4);
  gn.weight.value = random_mat(1, 4, 4);
  gn.bias.value = random_mat(1, 4, 5);
  const int B = 2, P = 5;
  Mat x = random_mat(B * P, 4, 6, 2.0f);
  om::GroupNorm::Cache c;
  Mat y = gn.forward(x, B, &c);
  // xhat of group 0 of sample 0 has zero mean
  EXPECT_NEAR(c.xhat.block(0, 0, P, 2).mean(), 0.0, 1e-5);
  Mat R = random_mat(B * P, 4, 7);
  auto f = [&] { return weighted_sum(gn.forward(x, B, nullptr), R); };
  Mat dx = gn.backward(R, B, c);
  EXPECT_TRUE(grad_matches(dx, numeric_grad(x, f, 1e-3f)));
  EXPECT_TRUE(grad_matches(gn.weight.grad, numeric_grad(gn.weight.value, f)));
  EXPECT_TRUE(grad_matches(gn.bias.grad, numeric_grad(gn.bias.value, f)));
}
