// WTA loss (Eq. 2): the winner, its gradient, and nothing for the losers.
#include <gtest/gtest.h>

#include "grad_check.hpp"
#include "olivia/model/error.hpp"
#include "olivia/model/tpn.hpp"

namespace om = olivia::model;
using olivia::test::grad_matches;
using olivia::test::numeric_grad;
using olivia::test::random_mat;
using om::Mat;

TEST(Wta, WinnerIsClosestByMeanXyDistance) {
  const int P = 3;
  Mat e = Mat::Zero(1, 3 * P);
  e << 0, 0, 0, 1, 0, 0, 2, 0, 0;
  Mat far = e, near = e, mid = e;
  far(0, 4) = 2.0f;
  near(0, 4) = 0.1f;
  mid(0, 7) = 0.5f;
  const auto r = om::wta_loss({far, mid, near}, e, 0.0f);
  EXPECT_EQ(r.winners[0], 2);
  EXPECT_NEAR(r.loss, 0.01 / 2, 1e-6);  // mean over the 2 future poses of 0.1^2
  EXPECT_EQ(r.dtraj[0].cwiseAbs().sum(), 0.0f);
  EXPECT_EQ(r.dtraj[1].cwiseAbs().sum(), 0.0f);
  EXPECT_GT(r.dtraj[2].cwiseAbs().sum(), 0.0f);
}

TEST(Wta, Gradient) {
  const int B = 3, P = 5;
  std::vector<Mat> t;
  for (int k = 0; k < 4; ++k) t.push_back(random_mat(B, 3 * P, 1 + k));
  const Mat e = random_mat(B, 3 * P, 9);
  const auto r = om::wta_loss(t, e, 0.3f);
  for (int k = 0; k < 4; ++k) {
    auto f = [&] { return om::wta_loss(t, e, 0.3f).loss; };
    // The winner does not change under a 1e-3 perturbation of random data.
    EXPECT_TRUE(grad_matches(r.dtraj[k],
                             numeric_grad(t[k], f, 1e-3f), 1e-2))
        << k;
  }
}

TEST(Wta, RejectsShapeMismatch) {
  EXPECT_THROW(om::wta_loss({Mat::Zero(1, 9)}, Mat::Zero(1, 12)), olivia::model::ModelError);
}
