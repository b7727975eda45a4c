// Param, the parameter registry helpers and seeded initialisation.
#include "olivia/model/tensor.hpp"

#include <cmath>
#include <sstream>

#include <Eigen/Core>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace olivia::model {

std::pair<int64_t, int64_t> matrix_dims(const std::vector<int64_t>& shape) {
  if (shape.empty()) return {1, 1};
  if (shape.size() == 1) return {1, shape[0]};
  int64_t cols = 1;
  for (size_t i = 1; i < shape.size(); ++i) cols *= shape[i];
  return {shape[0], cols};
}

std::string shape_string(const std::vector<int64_t>& shape) {
  std::ostringstream os;
  os << '[';
  for (size_t i = 0; i < shape.size(); ++i) os << (i ? ", " : "") << shape[i];
  os << ']';
  return os.str();
}

Param::Param(std::vector<int64_t> s) { reset(std::move(s)); }

void Param::reset(std::vector<int64_t> s) {
  shape = std::move(s);
  auto [r, c] = matrix_dims(shape);
  value = Mat::Zero(r, c);
  grad = Mat::Zero(r, c);
}

void Param::zero_grad() {
  if (grad.rows() != value.rows() || grad.cols() != value.cols())
    grad = Mat::Zero(value.rows(), value.cols());
  else
    grad.setZero();
}

void zero_grads(const ParamList& params) {
  for (const auto& np : params) np.param->zero_grad();
}

Param* find_param(const ParamList& params, const std::string& name) {
  for (const auto& np : params)
    if (np.name == name) return np.param;
  return nullptr;
}

void init_normal(Param& p, float stddev, Rng& rng) {
  std::normal_distribution<float> d(0.0f, stddev);
  for (Eigen::Index i = 0; i < p.value.size(); ++i) p.value.data()[i] = d(rng);
}

void init_uniform(Param& p, float bound, Rng& rng) {
  std::uniform_real_distribution<float> d(-bound, bound);
  for (Eigen::Index i = 0; i < p.value.size(); ++i) p.value.data()[i] = d(rng);
}

void init_constant(Param& p, float value) { p.value.setConstant(value); }

void init_fan_in_uniform(Param& p, int64_t fan_in, Rng& rng) {
  init_uniform(p, 1.0f / std::sqrt(static_cast<float>(fan_in > 0 ? fan_in : 1)), rng);
}

void set_num_threads(int threads) {
  if (threads < 1) threads = 1;
#ifdef _OPENMP
  omp_set_num_threads(threads);
#endif
  Eigen::setNbThreads(threads);
}

int num_threads() { return Eigen::nbThreads(); }

}  // namespace olivia::model
