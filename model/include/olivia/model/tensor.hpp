// Basic types of the neural core: row-major float matrices, named parameters
// (value + grad) and seeded initialisation. Shape legend: model/README.md.
//
// Convention: activations are row-major Eigen matrices with one row per token
// (or per sample) and one column per channel, e.g. x (B*T, C). A batch of
// sequences is stacked along the rows, sample-major: row b*T + t.
#pragma once

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace olivia::model {

using Mat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowVec = Eigen::Matrix<float, 1, Eigen::Dynamic>;
using MatD = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// A trainable tensor. `shape` is the tensor's shape as stored in a checkpoint
// (PyTorch order). `value` holds it as a matrix: rows = shape[0] (1 for 0-D and
// 1-D tensors), cols = product of the remaining dims. So a Linear weight
// (out, in) is (out x in), a bias (out) is (1 x out), a conv weight
// (O, I, kh, kw) is (O x I*kh*kw), logit_scale () is (1 x 1).
struct Param {
  std::vector<int64_t> shape;
  Mat value;
  Mat grad;  // same size as value; backward passes accumulate into it
  bool requires_grad = true;

  Param() = default;
  explicit Param(std::vector<int64_t> shape);
  // Resizes value and grad to `shape`, both zero.
  void reset(std::vector<int64_t> shape);
  void zero_grad();
  int64_t numel() const { return value.size(); }
};

// (rows, cols) of the matrix that holds a tensor of `shape` (see Param).
std::pair<int64_t, int64_t> matrix_dims(const std::vector<int64_t>& shape);
std::string shape_string(const std::vector<int64_t>& shape);

// The parameter registry: (name, Param*) pairs in a stable order. Layers append
// their parameters with a prefix ("visual.transformer.resblocks.0.attn.");
// the optimiser, gradient clipping and safetensors I/O all work on it.
struct NamedParam {
  std::string name;
  Param* param;
};
using ParamList = std::vector<NamedParam>;

void zero_grads(const ParamList& params);
// Finds a parameter by name; nullptr when absent.
Param* find_param(const ParamList& params, const std::string& name);

// Seeded initialisation. All initialisers draw from one Rng so a seed fixes a model.
using Rng = std::mt19937_64;
void init_normal(Param& p, float stddev, Rng& rng);
void init_uniform(Param& p, float bound, Rng& rng);  // U(-bound, bound)
void init_constant(Param& p, float value);
// PyTorch's default for Linear/Conv: U(-1/sqrt(fan_in), 1/sqrt(fan_in)).
void init_fan_in_uniform(Param& p, int64_t fan_in, Rng& rng);

// Sets the number of threads Eigen's matrix products use (OpenMP when built with it).
void set_num_threads(int threads);
int num_threads();

}  // namespace olivia::model
