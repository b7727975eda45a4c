// Optimisation: AdamW (decoupled weight decay, Loshchilov & Hutter), cosine
// annealing with linear warm-up, global-norm gradient clipping, early stopping
// on the validation loss. All work on a ParamList (tensor.hpp).
#pragma once

#include <cstdint>
#include <limits>
#include <filesystem>
#include <unordered_map>

#include "olivia/model/tensor.hpp"

namespace olivia::model {

struct AdamWConfig {
  float lr = 1e-4f;
  float beta1 = 0.9f;
  float beta2 = 0.999f;
  float eps = 1e-8f;
  float weight_decay = 0.01f;  // decoupled: p -= lr * wd * p
};

// torch.optim.AdamW semantics. Skips params with !requires_grad.
class AdamW {
 public:
  explicit AdamW(AdamWConfig config = {});
  // One update with the current grads; `lr` overrides config.lr when >= 0
  // (pass the scheduler's value). Does not zero the grads.
  void step(const ParamList& params, float lr = -1.0f);
  int64_t steps() const { return t_; }
  // The moments of every parameter in `params` (that has taken a step) as
  // "adamw.m.<name>" / "adamw.v.<name>" tensors and the step count as metadata
  // "adamw.t", for a resumable checkpoint; restore_state reads them back (a
  // parameter without moments in the file starts from zero, as on its first step).
  void save_state(const std::filesystem::path& path, const ParamList& params) const;
  void restore_state(const std::filesystem::path& path, const ParamList& params);
  const AdamWConfig& config() const { return config_; }

 private:
  struct Moments {
    Mat m, v;
  };
  AdamWConfig config_;
  int64_t t_ = 0;
  std::unordered_map<const Param*, Moments> state_;
};

// lr(step): linear warm-up from 0 to base_lr over warmup_steps, then cosine
// from base_lr to min_lr at total_steps (held at min_lr afterwards).
struct CosineSchedule {
  float base_lr = 1e-4f;
  float min_lr = 0.0f;
  int64_t warmup_steps = 0;
  int64_t total_steps = 1;
  float lr(int64_t step) const;
};

// Scales all grads so their global L2 norm is at most max_norm (as
// torch.nn.utils.clip_grad_norm_). Returns the norm before clipping.
double clip_grad_norm(const ParamList& params, double max_norm);

// Early stopping on the validation loss: update() once per epoch.
class EarlyStopping {
 public:
  explicit EarlyStopping(int patience = 10, double min_delta = 0.0);
  // Returns true when training should stop (no improvement for `patience` epochs).
  bool update(double val_loss);
  bool improved() const { return improved_; }  // the last update was a new best
  double best() const { return best_; }
  int best_epoch() const { return best_epoch_; }
  int epoch() const { return epoch_; }

 private:
  int patience_;
  double min_delta_;
  double best_ = std::numeric_limits<double>::infinity();
  int best_epoch_ = -1;
  int epoch_ = -1;
  int bad_epochs_ = 0;
  bool improved_ = false;
};

}  // namespace olivia::model
