// conv2d (channels-last, im2col) and group norm.
#include <cmath>
#include <string>

#include "olivia/model/error.hpp"
#include "olivia/model/ops.hpp"

namespace olivia::model {

namespace {
void check_conv(const Mat& x, const Conv2dShape& s) {
  if (x.rows() != static_cast<Eigen::Index>(s.batch) * s.height * s.width ||
      x.cols() != s.in_channels)
    throw ModelError(ErrorKind::kInvalidArgument,
                     "conv2d: input is (" + std::to_string(x.rows()) + ", " +
                         std::to_string(x.cols()) + "), expected (" +
                         std::to_string(s.batch * s.height * s.width) + ", " +
                         std::to_string(s.in_channels) + ")");
  if (s.out_height() <= 0 || s.out_width() <= 0)
    throw ModelError(ErrorKind::kInvalidArgument, "conv2d: input smaller than the kernel");
}

// Calls f(col_row, in_row, tap) for every kernel tap of every output pixel that lands
// inside the input (taps on the zero padding are skipped), in the order b, oy, ox, ky, kx:
// col_row is the output pixel's row of the im2col matrix, in_row the input pixel's row
// and tap = ky * k + kx.
template <class F>
void for_each_tap(const Conv2dShape& s, F&& f) {
  const int ho = s.out_height(), wo = s.out_width(), k = s.kernel;
  for (int b = 0; b < s.batch; ++b)
    for (int oy = 0; oy < ho; ++oy)
      for (int ox = 0; ox < wo; ++ox) {
        const Eigen::Index col_row = (static_cast<Eigen::Index>(b) * ho + oy) * wo + ox;
        for (int ky = 0; ky < k; ++ky) {
          const int iy = oy * s.stride - s.padding + ky;
          if (iy < 0 || iy >= s.height) continue;
          for (int kx = 0; kx < k; ++kx) {
            const int ix = ox * s.stride - s.padding + kx;
            if (ix < 0 || ix >= s.width) continue;
            f(col_row, (static_cast<Eigen::Index>(b) * s.height + iy) * s.width + ix, ky * k + kx);
          }
        }
      }
}
}  // namespace

Mat im2col(const Mat& x, const Conv2dShape& s) {
  check_conv(x, s);
  const int k = s.kernel, c = s.in_channels;
  Mat cols = Mat::Zero(static_cast<Eigen::Index>(s.batch) * s.out_height() * s.out_width(), c * k * k);
  for_each_tap(s, [&](Eigen::Index col_row, Eigen::Index in_row, int tap) {
    float* dst = cols.row(col_row).data();
    const float* src = x.row(in_row).data();
    // PyTorch weight order (c, ky, kx)
    for (int ch = 0; ch < c; ++ch) dst[ch * k * k + tap] = src[ch];
  });
  return cols;
}

Mat col2im(const Mat& dcols, const Conv2dShape& s) {
  const int k = s.kernel, c = s.in_channels;
  Mat dx = Mat::Zero(static_cast<Eigen::Index>(s.batch) * s.height * s.width, c);
  for_each_tap(s, [&](Eigen::Index col_row, Eigen::Index in_row, int tap) {
    const float* src = dcols.row(col_row).data();
    float* dst = dx.row(in_row).data();
    for (int ch = 0; ch < c; ++ch) dst[ch] += src[ch * k * k + tap];
  });
  return dx;
}

Mat conv2d_forward(const Mat& x, const Mat& W, const Mat* b, const Conv2dShape& s) {
  if (W.rows() != s.out_channels || W.cols() != s.in_channels * s.kernel * s.kernel)
    throw ModelError(ErrorKind::kInvalidArgument, "conv2d: weight shape does not match");
  return linear_forward(im2col(x, s), W, b);
}

Mat conv2d_backward(const Mat& dy, const Mat& x, const Mat& W, Mat* dW, Mat* db,
                    const Conv2dShape& s, bool want_dx) {
  const Mat cols = im2col(x, s);
  Mat dcols = linear_backward(dy, cols, W, dW, db, want_dx);
  if (!want_dx) return Mat();
  return col2im(dcols, s);
}

Mat nchw_to_channels_last(const float* data, int batch, int channels, int height, int width) {
  Mat x(static_cast<Eigen::Index>(batch) * height * width, channels);
  const size_t plane = static_cast<size_t>(height) * width;
  for (int b = 0; b < batch; ++b)
    for (int c = 0; c < channels; ++c) {
      const float* src = data + (static_cast<size_t>(b) * channels + c) * plane;
      for (size_t p = 0; p < plane; ++p) x(static_cast<Eigen::Index>(b * plane + p), c) = src[p];
    }
  return x;
}

// ---- group norm ------------------------------------------------------------------
Mat group_norm_forward(const Mat& x, int batch, int groups, const Mat& gamma, const Mat& beta,
                       float eps, GroupNormCache* cache) {
  const Eigen::Index c = x.cols();
  if (groups <= 0 || c % groups != 0 || x.rows() % batch != 0)
    throw ModelError(ErrorKind::kInvalidArgument, "group_norm: channels not divisible by groups");
  const Eigen::Index p = x.rows() / batch, cg = c / groups;
  Mat xhat(x.rows(), c);
  Mat rstd(batch, groups);
  for (int b = 0; b < batch; ++b)
    for (int g = 0; g < groups; ++g) {
      auto blk = x.block(b * p, g * cg, p, cg);
      const double mean = blk.cast<double>().mean();
      const double var = (blk.cast<double>().array() - mean).square().mean();
      const float r = static_cast<float>(1.0 / std::sqrt(var + eps));
      rstd(b, g) = r;
      xhat.block(b * p, g * cg, p, cg) = ((blk.array() - static_cast<float>(mean)) * r).matrix();
    }
  Mat y = (xhat.array().rowwise() * gamma.row(0).array()).rowwise() + beta.row(0).array();
  if (cache) {
    cache->xhat = std::move(xhat);
    cache->rstd = std::move(rstd);
  }
  return y;
}

Mat group_norm_backward(const Mat& dy, int batch, int groups, const GroupNormCache& cache,
                        const Mat& gamma, Mat* dgamma, Mat* dbeta) {
  const Eigen::Index c = dy.cols(), p = dy.rows() / batch, cg = c / groups;
  if (dgamma) dgamma->row(0) += (dy.array() * cache.xhat.array()).colwise().sum().matrix();
  if (dbeta) dbeta->row(0) += dy.colwise().sum();
  Mat dxhat = (dy.array().rowwise() * gamma.row(0).array()).matrix();
  Mat dx(dy.rows(), c);
  const double m = static_cast<double>(p * cg);
  for (int b = 0; b < batch; ++b)
    for (int g = 0; g < groups; ++g) {
      auto d = dxhat.block(b * p, g * cg, p, cg);
      auto xh = cache.xhat.block(b * p, g * cg, p, cg);
      const float m1 = static_cast<float>(d.cast<double>().sum() / m);
      const float m2 = static_cast<float>((d.array() * xh.array()).cast<double>().sum() / m);
      dx.block(b * p, g * cg, p, cg) =
          ((d.array() - m1 - xh.array() * m2) * cache.rstd(b, g)).matrix();
    }
  return dx;
}

}  // namespace olivia::model
