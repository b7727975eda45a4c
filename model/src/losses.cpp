// SC-CLIP loss (Eq. 3, Long-CLIP's symmetric form with PCE) and the SIT loss (Eq. 4).
#include "olivia/model/losses.hpp"

#include <cmath>
#include <numeric>
#include <string>

#include <Eigen/SVD>

#include "olivia/model/error.hpp"
#include "olivia/model/ops.hpp"

namespace olivia::model {

Mat pce_forward(const Mat& x, int k, PceCache* cache) {
  const Eigen::Index n = x.rows(), d = x.cols();
  if (n <= k + 1 || d <= k) {  // centred rank <= n - 1 <= k: exact reconstruction
    if (cache) {
      cache->identity = true;
      cache->basis.resize(0, 0);
    }
    return x;
  }
  const Eigen::RowVectorXd mean = x.cast<double>().colwise().mean();
  const Eigen::MatrixXd xc = x.cast<double>().rowwise() - mean;
  Eigen::BDCSVD<Eigen::MatrixXd> svd(xc, Eigen::ComputeThinV);
  const Mat basis = svd.matrixV().leftCols(k).cast<float>();  // (D, k), singular values descending
  const Mat m = mean.cast<float>();
  // Y = (X - m) P P^T + m
  Mat y = ((x.rowwise() - m.row(0)) * basis) * basis.transpose();
  y.rowwise() += m.row(0);
  if (cache) {
    cache->identity = false;
    cache->basis = basis;
  }
  return y;
}

Mat pce_backward(const Mat& dy, const PceCache& cache) {
  if (cache.identity) return dy;
  // Y = X Q + 1 m^T (I - Q), Q = P P^T fixed, m = X^T 1 / N:
  // dX = dY Q + (1/N) 1 (1^T dY (I - Q))
  const Mat& p = cache.basis;
  Mat dx = (dy * p) * p.transpose();
  const Mat col = dy.colwise().sum();
  const Mat t = (col - (col * p) * p.transpose()) / static_cast<float>(dy.rows());
  dx.rowwise() += t.row(0);
  return dx;
}

namespace {
void check_pair(const Mat& a, const Mat& b, const char* what) {
  if (a.rows() != b.rows() || a.cols() != b.cols() || a.rows() == 0)
    throw ModelError(ErrorKind::kInvalidArgument, std::string(what) + ": feature shapes differ or are empty");
}

struct SymmetricCe {
  double loss = 0.0;
  Mat da, db;
  double dlogit_scale = 0.0;
};
// [CE(s A B^T, arange) + CE(s B A^T, arange)] / 2 for normalised A, B (N, D).
SymmetricCe symmetric_ce(const Mat& a, const Mat& b, float s, float smoothing) {
  const Eigen::Index n = a.rows();
  std::vector<int> labels(n);
  std::iota(labels.begin(), labels.end(), 0);
  const Mat sim = a * b.transpose();
  const Mat logits = s * sim;
  Mat d1, d2;
  const double l1 = cross_entropy_forward_backward(logits, labels, smoothing, &d1);
  const double l2 = cross_entropy_forward_backward(logits.transpose(), labels, smoothing, &d2);
  const Mat dl = 0.5f * (d1 + d2.transpose());  // d loss / d logits
  SymmetricCe r;
  r.loss = 0.5 * (l1 + l2);
  r.da = s * (dl * b);
  r.db = s * (dl.transpose() * a);
  r.dlogit_scale = (dl.cast<double>().array() * logits.cast<double>().array()).sum();  // ds/dls = s
  return r;
}
}  // namespace

ScClipLossResult sc_clip_loss(const Mat& image, const Mat& text_long, const Mat& text_short,
                              float logit_scale, const ScClipLossConfig& config) {
  check_pair(image, text_long, "sc_clip_loss");
  check_pair(image, text_short, "sc_clip_loss");
  const float s = std::exp(logit_scale);
  RowVec n_i, n_tl, n_ts, n_is;
  const Mat i = l2_normalize_forward(image, &n_i);
  const Mat tl = l2_normalize_forward(text_long, &n_tl);
  const Mat ts = l2_normalize_forward(text_short, &n_ts);
  PceCache pce;
  const Mat is_raw = pce_forward(i, config.pca_components, &pce);
  const Mat is = l2_normalize_forward(is_raw, &n_is);

  const SymmetricCe lg = symmetric_ce(i, tl, s, config.label_smoothing);
  const SymmetricCe sh = symmetric_ce(is, ts, s, config.label_smoothing);
  ScClipLossResult r;
  r.loss_long = lg.loss;
  r.loss_short = sh.loss;
  r.loss = lg.loss + sh.loss;
  r.d_logit_scale = lg.dlogit_scale + sh.dlogit_scale;
  const Mat d_is_raw = l2_normalize_backward(sh.da, is, n_is);
  const Mat d_i = lg.da + pce_backward(d_is_raw, pce);
  r.d_image = l2_normalize_backward(d_i, i, n_i);
  r.d_text_long = l2_normalize_backward(lg.db, tl, n_tl);
  r.d_text_short = l2_normalize_backward(sh.db, ts, n_ts);
  return r;
}

SitLossResult sit_loss(const Mat& image, const Mat& text, float logit_scale, bool mean) {
  check_pair(image, text, "sit_loss");
  const Eigen::Index n = image.rows();
  const float s = std::exp(logit_scale);  // 1 / mu, frozen
  RowVec n_i, n_t;
  const Mat i = l2_normalize_forward(image, &n_i);
  const Mat t = l2_normalize_forward(text, &n_t);
  std::vector<int> labels(n);
  std::iota(labels.begin(), labels.end(), 0);
  const Mat logits = s * (i * t.transpose());  // cos / mu, one softmax per image row
  Mat dl;
  const double ce = cross_entropy_forward_backward(logits, labels, 0.0f, &dl);
  const float scale = mean ? 1.0f : static_cast<float>(n);
  dl *= scale;
  SitLossResult r;
  r.loss = mean ? ce : ce * static_cast<double>(n);
  r.d_image = l2_normalize_backward(s * (dl * t), i, n_i);
  r.d_text = l2_normalize_backward(s * (dl.transpose() * i), t, n_t);
  return r;
}

AnchorLossResult anchor_loss(const Mat& embedding, const Mat& anchor, float weight) {
  check_pair(embedding, anchor, "anchor_loss");
  AnchorLossResult r;
  const Eigen::Index n = embedding.rows();
  if (n == 0) {
    r.d_embedding = Mat::Zero(0, embedding.cols());
    return r;
  }
  RowVec norms;
  const Mat y = l2_normalize_forward(embedding, &norms);
  const Mat diff = y - anchor;
  const float scale = weight / static_cast<float>(n);
  r.loss = static_cast<double>(scale) * static_cast<double>(diff.squaredNorm());
  r.d_embedding = l2_normalize_backward(2.0f * scale * diff, y, norms);
  return r;
}

}  // namespace olivia::model
