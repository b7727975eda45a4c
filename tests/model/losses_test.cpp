// SC-CLIP loss (Eq. 3), PCE, SIT loss (Eq. 4) (model/src/losses.cpp).
#include "olivia/model/losses.hpp"

#include <cmath>

#include <Eigen/SVD>
#include <gtest/gtest.h>

#include "grad_check.hpp"
#include "olivia/model/ops.hpp"

namespace om = olivia::model;
using olivia::test::grad_matches;
using olivia::test::numeric_grad;
using olivia::test::random_mat;
using olivia::test::weighted_sum;
using om::Mat;

TEST(Pce, IdentityForSmallBatchesAndProjectionForLarge) {
  Mat small = random_mat(33, 48, 1);
  EXPECT_EQ(om::pce_forward(small, 32, nullptr), small);
  Mat x = random_mat(40, 48, 2);
  om::PceCache c;
  Mat y = om::pce_forward(x, 32, &c);
  ASSERT_FALSE(c.identity);
  EXPECT_EQ(c.basis.rows(), 48);
  EXPECT_EQ(c.basis.cols(), 32);
  EXPECT_GT((y - x).cwiseAbs().maxCoeff(), 1e-3);  // it really drops components
  // same mean; applying PCE twice changes nothing (projection)
  EXPECT_LT((y.colwise().mean() - x.colwise().mean()).cwiseAbs().maxCoeff(), 1e-5);
  EXPECT_LT((om::pce_forward(y, 32, nullptr) - y).cwiseAbs().maxCoeff(), 1e-4);
  // rank: centred output has rank 32
  Eigen::MatrixXf yc = (y.rowwise() - y.colwise().mean()).cast<float>();
  Eigen::JacobiSVD<Eigen::MatrixXf> svd(yc);
  EXPECT_LT(svd.singularValues()(32), 1e-4 * svd.singularValues()(0));
}

TEST(Pce, GradientWithBasisHeldFixed) {
  Mat x = random_mat(40, 36, 3);
  om::PceCache c;
  om::pce_forward(x, 32, &c);
  Mat R = random_mat(40, 36, 4);
  const Mat basis = c.basis;
  // numeric gradient of the same function with the basis frozen (stop-gradient)
  auto f = [&] {
    const Mat m = x.colwise().mean();
    Mat y = ((x.rowwise() - m.row(0)) * basis) * basis.transpose();
    y.rowwise() += m.row(0);
    return weighted_sum(y, R);
  };
  EXPECT_TRUE(grad_matches(om::pce_backward(R, c), numeric_grad(x, f)));
}

namespace {
void check_sc_clip(int n, int d, float smoothing) {
  Mat img = random_mat(n, d, 10), tl = random_mat(n, d, 11), ts = random_mat(n, d, 12);
  tl += 0.5f * img;  // some alignment
  ts += 0.5f * img;
  float ls = 1.5f;
  om::ScClipLossConfig cfg;
  cfg.label_smoothing = smoothing;
  auto r = om::sc_clip_loss(img, tl, ts, ls, cfg);
  EXPECT_NEAR(r.loss, r.loss_long + r.loss_short, 1e-9);
  // The PCE basis is a stop-gradient: freeze it at the unperturbed features.
  om::PceCache frozen;
  om::pce_forward(om::l2_normalize_forward(img), 32, &frozen);
  auto loss_frozen = [&](const Mat& i_raw, const Mat& l, const Mat& s, float lsc) {
    Mat i = om::l2_normalize_forward(i_raw);
    Mat is = i;
    if (!frozen.identity) {
      const Mat m = i.colwise().mean();
      is = ((i.rowwise() - m.row(0)) * frozen.basis) * frozen.basis.transpose();
      is.rowwise() += m.row(0);
    }
    is = om::l2_normalize_forward(is);
    // independent symmetric CE through the op
    auto sym = [&](const Mat& a, const Mat& b) {
      std::vector<int> lab(a.rows());
      for (int k = 0; k < a.rows(); ++k) lab[k] = k;
      Mat lg = std::exp(lsc) * a * b.transpose();
      return 0.5 * (om::cross_entropy_forward_backward(lg, lab, smoothing, nullptr) +
                    om::cross_entropy_forward_backward(lg.transpose(), lab, smoothing, nullptr));
    };
    return sym(i, om::l2_normalize_forward(l)) + sym(is, om::l2_normalize_forward(s));
  };
  EXPECT_NEAR(loss_frozen(img, tl, ts, ls), r.loss, 1e-5);
  auto f = [&] { return loss_frozen(img, tl, ts, ls); };
  EXPECT_TRUE(grad_matches(r.d_image, numeric_grad(img, f, 1e-3f)));
  EXPECT_TRUE(grad_matches(r.d_text_long, numeric_grad(tl, f, 1e-3f)));
  EXPECT_TRUE(grad_matches(r.d_text_short, numeric_grad(ts, f, 1e-3f)));
  Mat lsm = Mat::Constant(1, 1, ls);
  auto fl = [&] { return loss_frozen(img, tl, ts, lsm(0, 0)); };
  EXPECT_TRUE(grad_matches(Mat::Constant(1, 1, static_cast<float>(r.d_logit_scale)), numeric_grad(lsm, fl, 1e-3f)));
}
}  // namespace

TEST(ScClipLoss, GradientsSmallBatchIdentityPce) { check_sc_clip(6, 16, 0.0f); }
TEST(ScClipLoss, GradientsLargeBatchRealPceWithSmoothing) { check_sc_clip(40, 40, 0.1f); }

TEST(ScClipLoss, PerfectAlignmentGivesLowLoss) {
  Mat img = random_mat(8, 16, 20);
  auto good = om::sc_clip_loss(img, img, img, std::log(100.0f));
  auto bad = om::sc_clip_loss(img, random_mat(8, 16, 21), random_mat(8, 16, 22), std::log(100.0f));
  EXPECT_LT(good.loss, 0.01);
  EXPECT_GT(bad.loss, 1.0);
}

TEST(SitLoss, ValueIsSumOfImageToTextCeAndGradients) {
  const int n = 5, d = 12;
  Mat img = random_mat(n, d, 30), txt = random_mat(n, d, 31);
  const float ls = 2.0f;
  auto r = om::sit_loss(img, txt, ls);
  // by hand: one softmax over the batch's texts per image, summed (Eq. 4)
  Mat i = om::l2_normalize_forward(img), t = om::l2_normalize_forward(txt);
  Mat lg = std::exp(ls) * i * t.transpose();
  double ref = 0;
  for (int k = 0; k < n; ++k) ref += -(lg(k, k) - std::log(lg.row(k).array().exp().sum()));
  EXPECT_NEAR(r.loss, ref, 1e-4);
  EXPECT_NEAR(om::sit_loss(img, txt, ls, true).loss, ref / n, 1e-5);
  auto f = [&] { return om::sit_loss(img, txt, ls).loss; };
  EXPECT_TRUE(grad_matches(r.d_image, numeric_grad(img, f, 1e-3f)));
  EXPECT_TRUE(grad_matches(r.d_text, numeric_grad(txt, f, 1e-3f)));
}

TEST(AnchorLoss, ValueAndGradient) {
  const int n = 4, d = 10;
  Mat emb = random_mat(n, d, 40);
  const Mat anchor = om::l2_normalize_forward(random_mat(n, d, 41));
  const float w = 3.0f;
  const auto r = om::anchor_loss(emb, anchor, w);
  const Mat y = om::l2_normalize_forward(emb);
  EXPECT_NEAR(r.loss, w / n * (y - anchor).squaredNorm(), 1e-5);
  auto f = [&] { return om::anchor_loss(emb, anchor, w).loss; };
  EXPECT_TRUE(grad_matches(r.d_embedding, numeric_grad(emb, f, 1e-3f)));
  // at the anchor: no loss, no gradient; the embedding's length does not matter
  const auto at = om::anchor_loss(2.5f * anchor, anchor, w);
  EXPECT_NEAR(at.loss, 0.0, 1e-10);
  EXPECT_LT(at.d_embedding.cwiseAbs().maxCoeff(), 1e-6f);
}
