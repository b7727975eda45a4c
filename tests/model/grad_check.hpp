// Central finite-difference gradient checks for the model tests.
// Loss functions are L(y) = sum(y .* R) for a fixed random R, evaluated in double,
// so dL/dy = R. A check passes when max|analytic - numeric| / max(max|numeric|, 1e-3)
// <= tol; grad_matches also verifies that the SAME check rejects a copy of the
// analytic gradient with its largest entry perturbed by 5%, so the tolerance is
// tight enough to catch a wrong gradient.
#pragma once

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <sstream>

#include <gtest/gtest.h>

#include "olivia/model/tensor.hpp"

namespace olivia::test {

using model::Mat;

inline Mat random_mat(Eigen::Index rows, Eigen::Index cols, uint64_t seed, float scale = 1.0f) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> d(0.0f, scale);
  Mat m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = d(rng);
  return m;
}

inline double weighted_sum(const Mat& y, const Mat& r) {
  return (y.cast<double>().array() * r.cast<double>().array()).sum();
}

// d f / d x by central differences; x is perturbed in place and restored.
inline Mat numeric_grad(Mat& x, const std::function<double()>& f, float eps = 1e-2f) {
  Mat g(x.rows(), x.cols());
  for (Eigen::Index i = 0; i < x.size(); ++i) {
    const float old = x.data()[i];
    x.data()[i] = old + eps;
    const double fp = f();
    x.data()[i] = old - eps;
    const double fm = f();
    x.data()[i] = old;
    g.data()[i] = static_cast<float>((fp - fm) / (2.0 * static_cast<double>(eps)));
  }
  return g;
}

inline double grad_rel_error(const Mat& a, const Mat& n) {
  if (a.rows() != n.rows() || a.cols() != n.cols()) return INFINITY;
  const double scale = std::max(static_cast<double>(n.cwiseAbs().maxCoeff()), 1e-3);
  return static_cast<double>((a - n).cwiseAbs().maxCoeff()) / scale;
}

inline ::testing::AssertionResult grad_matches(const Mat& analytic, const Mat& numeric,
                                               double tol = 1e-2) {
  const double err = grad_rel_error(analytic, numeric);
  if (!(err <= tol)) {
    std::ostringstream os;
    os << "gradient mismatch: rel error " << err << " > " << tol << "\nanalytic:\n"
       << analytic.topRows(std::min<Eigen::Index>(analytic.rows(), 4)) << "\nnumeric:\n"
       << numeric.topRows(std::min<Eigen::Index>(numeric.rows(), 4));
    return ::testing::AssertionFailure() << os.str();
  }
  // The check must be able to fail: perturb the largest entry by 5%.
  Mat bad = analytic;
  Eigen::Index idx = 0;
  numeric.cwiseAbs().reshaped<Eigen::RowMajor>().maxCoeff(&idx);
  bad.data()[idx] += 0.05f * std::max(std::abs(numeric.data()[idx]), 1e-3f);
  const double bad_err = grad_rel_error(bad, numeric);
  if (bad_err <= tol)
    return ::testing::AssertionFailure()
           << "check too loose: a 5% perturbed gradient passes (err " << bad_err << ")";
  return ::testing::AssertionSuccess() << "rel error " << err;
}

}  // namespace olivia::test
