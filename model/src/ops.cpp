// Elementwise ops, linear, layer norm, softmax, L2 norm, cross-entropy, embedding.
#include "olivia/model/ops.hpp"

#include <cmath>
#include <string>

#include "olivia/model/error.hpp"

namespace olivia::model {

namespace {
void check(bool ok, const std::string& what) {
  if (!ok) throw ModelError(ErrorKind::kInvalidArgument, what);
}
}  // namespace

// ---- linear ------------------------------------------------------------------
Mat linear_forward(const Mat& x, const Mat& W, const Mat* b) {
  check(x.cols() == W.cols(), "linear: input has " + std::to_string(x.cols()) +
                                  " features, weight expects " + std::to_string(W.cols()));
  Mat y(x.rows(), W.rows());
  y.noalias() = x * W.transpose();
  if (b && b->size() > 0) y.rowwise() += b->row(0);
  return y;
}

Mat linear_backward(const Mat& dy, const Mat& x, const Mat& W, Mat* dW, Mat* db, bool want_dx) {
  if (dW) dW->noalias() += dy.transpose() * x;
  if (db && db->size() > 0) db->row(0) += dy.colwise().sum();
  if (!want_dx) return Mat();
  Mat dx(dy.rows(), W.cols());
  dx.noalias() = dy * W;
  return dx;
}

// ---- layer norm ------------------------------------------------------------------
Mat layer_norm_forward(const Mat& x, const Mat& gamma, const Mat& beta, float eps,
                       LayerNormCache* cache) {
  const Eigen::Index n = x.rows(), c = x.cols();
  check(gamma.size() == c && beta.size() == c, "layer_norm: gamma/beta size != channels");
  Mat y(n, c);
  if (cache) {
    cache->xhat.resize(n, c);
    cache->rstd.resize(n);
  }
  const auto g = gamma.row(0).array();
  const auto bt = beta.row(0).array();
  for (Eigen::Index i = 0; i < n; ++i) {
    const auto row = x.row(i).array();
    const float mean = row.mean();
    const float var = (row - mean).square().mean();
    const float rstd = 1.0f / std::sqrt(var + eps);
    if (cache) {
      cache->xhat.row(i) = (row - mean) * rstd;
      cache->rstd(i) = rstd;
      y.row(i) = cache->xhat.row(i).array() * g + bt;
    } else {
      y.row(i) = (row - mean) * rstd * g + bt;
    }
  }
  return y;
}

Mat layer_norm_backward(const Mat& dy, const LayerNormCache& cache, const Mat& gamma,
                        Mat* dgamma, Mat* dbeta) {
  const Eigen::Index n = dy.rows(), c = dy.cols();
  if (dgamma) dgamma->row(0) += (dy.array() * cache.xhat.array()).colwise().sum().matrix();
  if (dbeta) dbeta->row(0) += dy.colwise().sum();
  Mat dx(n, c);
  const auto g = gamma.row(0).array();
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Array<float, 1, Eigen::Dynamic> dxhat = dy.row(i).array() * g;
    const float m1 = dxhat.mean();
    const float m2 = (dxhat * cache.xhat.row(i).array()).mean();
    dx.row(i) = (dxhat - m1 - cache.xhat.row(i).array() * m2) * cache.rstd(i);
  }
  return dx;
}

// ---- activations ----------------------------------------------------------------
Mat quick_gelu_forward(const Mat& x) {
  return (x.array() / (1.0f + (-1.702f * x.array()).exp())).matrix();
}
Mat quick_gelu_backward(const Mat& dy, const Mat& x) {
  const auto s = (1.0f / (1.0f + (-1.702f * x.array()).exp()));
  return (dy.array() * (s + 1.702f * x.array() * s * (1.0f - s))).matrix();
}

Mat gelu_forward(const Mat& x) {
  const float r = 1.0f / std::sqrt(2.0f);
  return x.unaryExpr([r](float v) { return 0.5f * v * (1.0f + std::erf(v * r)); });
}
Mat gelu_backward(const Mat& dy, const Mat& x) {
  const float r = 1.0f / std::sqrt(2.0f);
  const float k = 1.0f / std::sqrt(2.0f * 3.14159265358979f);
  Mat d = x.unaryExpr([r, k](float v) {
    return 0.5f * (1.0f + std::erf(v * r)) + v * k * std::exp(-0.5f * v * v);
  });
  return (dy.array() * d.array()).matrix();
}

Mat relu_forward(const Mat& x) { return x.cwiseMax(0.0f); }
Mat relu_backward(const Mat& dy, const Mat& x) {
  return (x.array() > 0.0f).select(dy, Mat::Zero(dy.rows(), dy.cols()));
}
Mat sigmoid_forward(const Mat& x) { return (1.0f / (1.0f + (-x.array()).exp())).matrix(); }
Mat tanh_forward(const Mat& x) { return x.array().tanh().matrix(); }

// ---- softmax ---------------------------------------------------------------------
void softmax_rows_inplace(Mat& x) {
  for (Eigen::Index i = 0; i < x.rows(); ++i) {
    auto row = x.row(i);
    const float m = row.maxCoeff();
    if (!std::isfinite(m)) {  // a fully masked row: all zeros
      row.setZero();
      continue;
    }
    row = (row.array() - m).exp();
    row /= row.sum();
  }
}
Mat softmax_rows_forward(const Mat& x) {
  Mat y = x;
  softmax_rows_inplace(y);
  return y;
}
Mat softmax_rows_backward(const Mat& dy, const Mat& y) {
  // dx = y * (dy - sum(dy * y))
  const Eigen::VectorXf dot = (dy.array() * y.array()).rowwise().sum();
  return (y.array() * (dy.colwise() - dot).array()).matrix();
}

// ---- L2 normalisation -------------------------------------------------------------
Mat l2_normalize_forward(const Mat& x, RowVec* norms, float eps) {
  Mat y(x.rows(), x.cols());
  if (norms) norms->resize(x.rows());
  for (Eigen::Index i = 0; i < x.rows(); ++i) {
    const float n = std::max(x.row(i).norm(), eps);
    if (norms) (*norms)(i) = n;
    y.row(i) = x.row(i) / n;
  }
  return y;
}
Mat l2_normalize_backward(const Mat& dy, const Mat& y, const RowVec& norms) {
  // y = x / |x|: dx = (dy - y (y . dy)) / |x|
  Mat dx(dy.rows(), dy.cols());
  for (Eigen::Index i = 0; i < dy.rows(); ++i) {
    const float d = y.row(i).dot(dy.row(i));
    dx.row(i) = (dy.row(i) - y.row(i) * d) / norms(i);
  }
  return dx;
}

// ---- cross-entropy --------------------------------------------------------------
double cross_entropy_forward_backward(const Mat& logits, const std::vector<int>& targets,
                                      float label_smoothing, Mat* dlogits) {
  const Eigen::Index n = logits.rows(), k = logits.cols();
  check(static_cast<Eigen::Index>(targets.size()) == n, "cross_entropy: targets != rows");
  if (dlogits) dlogits->resize(n, k);
  double total = 0.0;
  const double eps = label_smoothing;
  for (Eigen::Index i = 0; i < n; ++i) {
    const int t = targets[i];
    check(t >= 0 && t < k, "cross_entropy: target " + std::to_string(t) + " out of range");
    const auto row = logits.row(i).cast<double>().array();
    const double m = row.maxCoeff();
    const Eigen::ArrayXd e = (row - m).exp().transpose();
    const double lse = m + std::log(e.sum());
    const Eigen::ArrayXd logp = row.transpose() - lse;
    // loss = -sum_j q_j logp_j,  q = (1-eps) onehot + eps/K
    total += -(1.0 - eps) * logp(t) - eps / static_cast<double>(k) * logp.sum();
    if (dlogits) {
      Eigen::ArrayXd g = e / e.sum() - eps / static_cast<double>(k);
      g(t) -= 1.0 - eps;
      dlogits->row(i) = (g / static_cast<double>(n)).cast<float>().transpose();
    }
  }
  return total / static_cast<double>(n);
}

// ---- embedding -------------------------------------------------------------------
Mat embedding_forward(const Mat& table, const std::vector<int32_t>& ids) {
  Mat y(static_cast<Eigen::Index>(ids.size()), table.cols());
  for (size_t i = 0; i < ids.size(); ++i) {
    if (ids[i] < 0 || ids[i] >= table.rows())
      throw ModelError(ErrorKind::kInvalidArgument,
                       "embedding: token id " + std::to_string(ids[i]) + " out of range [0, " +
                           std::to_string(table.rows()) + ")");
    y.row(static_cast<Eigen::Index>(i)) = table.row(ids[i]);
  }
  return y;
}
void embedding_backward(const Mat& dy, const std::vector<int32_t>& ids, Mat& dtable) {
  for (size_t i = 0; i < ids.size(); ++i) dtable.row(ids[i]) += dy.row(static_cast<Eigen::Index>(i));
}

}  // namespace olivia::model
