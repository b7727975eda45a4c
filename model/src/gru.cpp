// GRU with PyTorch's gate convention (r, z, n); see layers.hpp.
#include <string>

#include "olivia/model/error.hpp"
#include "olivia/model/layers.hpp"

namespace olivia::model {

GRU::GRU(int input_size, int hidden)
    : weight_ih({3 * hidden, input_size}), weight_hh({3 * hidden, hidden}), bias_ih({3 * hidden}),
      bias_hh({3 * hidden}) {}

void GRU::parameters(const std::string& prefix, ParamList& out) {
  out.push_back({prefix + "weight_ih_l0", &weight_ih});
  out.push_back({prefix + "weight_hh_l0", &weight_hh});
  out.push_back({prefix + "bias_ih_l0", &bias_ih});
  out.push_back({prefix + "bias_hh_l0", &bias_hh});
}

void GRU::init(Rng& rng) {
  const int h = hidden_size();
  for (Param* p : {&weight_ih, &weight_hh, &bias_ih, &bias_hh}) init_fan_in_uniform(*p, h, rng);
}

Mat GRU::step(const Mat& x, const Mat& h, StepCache* cache) const {
  const int hs = hidden_size();
  if (x.cols() != input_size() || h.cols() != hs || x.rows() != h.rows())
    throw ModelError(ErrorKind::kInvalidArgument, "GRU: x (B, I) / h (B, H) shape mismatch");
  const Mat gi = linear_forward(x, weight_ih.value, &bias_ih.value);  // (B, 3H)
  const Mat gh = linear_forward(h, weight_hh.value, &bias_hh.value);  // (B, 3H)
  const Mat r = sigmoid_forward(gi.leftCols(hs) + gh.leftCols(hs));
  const Mat z = sigmoid_forward(gi.middleCols(hs, hs) + gh.middleCols(hs, hs));
  const Mat hn = gh.rightCols(hs);
  const Mat n = tanh_forward(gi.rightCols(hs) + (r.array() * hn.array()).matrix());
  Mat hnext = ((1.0f - z.array()) * n.array() + z.array() * h.array()).matrix();
  if (cache) {
    cache->x = x;
    cache->h_prev = h;
    cache->r = r;
    cache->z = z;
    cache->n = n;
    cache->hn = hn;
  }
  return hnext;
}

Mat GRU::step_backward(const Mat& dh, const StepCache& c, Mat* dx) {
  const int hs = hidden_size();
  const auto r = c.r.array(), z = c.z.array(), n = c.n.array();
  // h' = (1-z) n + z h
  const Eigen::ArrayXXf dn = dh.array() * (1.0f - z);
  const Eigen::ArrayXXf dz = dh.array() * (c.h_prev.array() - n);
  Mat dh_prev = (dh.array() * z).matrix();
  const Eigen::ArrayXXf dan = dn * (1.0f - n * n);          // pre-tanh
  const Eigen::ArrayXXf dar = dan * c.hn.array() * r * (1.0f - r);  // pre-sigmoid r
  const Eigen::ArrayXXf daz = dz * z * (1.0f - z);          // pre-sigmoid z
  Mat dgi(dh.rows(), 3 * hs), dgh(dh.rows(), 3 * hs);
  dgi << dar.matrix(), daz.matrix(), dan.matrix();
  dgh << dar.matrix(), daz.matrix(), (dan * r).matrix();
  Mat* dwi = weight_ih.requires_grad ? &weight_ih.grad : nullptr;
  Mat* dbi = bias_ih.requires_grad ? &bias_ih.grad : nullptr;
  Mat* dwh = weight_hh.requires_grad ? &weight_hh.grad : nullptr;
  Mat* dbh = bias_hh.requires_grad ? &bias_hh.grad : nullptr;
  Mat dxi = linear_backward(dgi, c.x, weight_ih.value, dwi, dbi, dx != nullptr);
  dh_prev += linear_backward(dgh, c.h_prev, weight_hh.value, dwh, dbh, true);
  if (dx) *dx = std::move(dxi);
  return dh_prev;
}

std::vector<Mat> GRU::forward(const std::vector<Mat>& xs, const Mat& h0, Cache* cache) const {
  std::vector<Mat> out;
  out.reserve(xs.size());
  if (cache) cache->steps.assign(xs.size(), StepCache{});
  Mat h = h0;
  for (size_t t = 0; t < xs.size(); ++t) {
    h = step(xs[t], h, cache ? &cache->steps[t] : nullptr);
    out.push_back(h);
  }
  return out;
}

Mat GRU::backward(const std::vector<Mat>& dys, const Cache& cache, std::vector<Mat>* dxs) {
  const size_t steps = cache.steps.size();
  if (dys.size() != steps) throw ModelError(ErrorKind::kInvalidArgument, "GRU: dys size != steps");
  if (dxs) dxs->assign(steps, Mat());
  if (steps == 0) return Mat();
  Mat dh = Mat::Zero(cache.steps[0].h_prev.rows(), hidden_size());
  for (size_t i = steps; i-- > 0;) {
    if (dys[i].size() > 0) dh += dys[i];
    dh = step_backward(dh, cache.steps[i], dxs ? &(*dxs)[i] : nullptr);
  }
  return dh;
}

}  // namespace olivia::model
