// AdamW, cosine schedule with warm-up, gradient clipping, early stopping.
#include "olivia/model/optim.hpp"

#include "olivia/model/error.hpp"
#include "olivia/model/safetensors.hpp"

#include <cmath>

namespace olivia::model {

AdamW::AdamW(AdamWConfig config) : config_(config) {}

void AdamW::step(const ParamList& params, float lr) {
  const float a = lr >= 0.0f ? lr : config_.lr;
  ++t_;
  const double bc1 = 1.0 - std::pow(static_cast<double>(config_.beta1), static_cast<double>(t_));
  const double bc2 = 1.0 - std::pow(static_cast<double>(config_.beta2), static_cast<double>(t_));
  const float step_size = static_cast<float>(a / bc1);
  const float bc2_sqrt = static_cast<float>(std::sqrt(bc2));
  for (const auto& np : params) {
    Param& p = *np.param;
    if (!p.requires_grad) continue;
    auto& st = state_[&p];
    if (st.m.size() != p.value.size()) {
      st.m = Mat::Zero(p.value.rows(), p.value.cols());
      st.v = Mat::Zero(p.value.rows(), p.value.cols());
    }
    // decoupled weight decay (torch.optim.AdamW): p *= 1 - lr * wd
    p.value *= 1.0f - a * config_.weight_decay;
    st.m = config_.beta1 * st.m + (1.0f - config_.beta1) * p.grad;
    st.v = config_.beta2 * st.v + (1.0f - config_.beta2) * p.grad.cwiseProduct(p.grad);
    p.value.array() -= step_size * st.m.array() / (st.v.array().sqrt() / bc2_sqrt + config_.eps);
  }
}

void AdamW::save_state(const std::filesystem::path& path, const ParamList& params) const {
  std::vector<Param> store;
  store.reserve(2 * params.size());
  ParamList out;
  for (const auto& np : params) {
    const auto it = state_.find(np.param);
    if (it == state_.end() || it->second.m.size() == 0) continue;
    for (const auto* which : {&it->second.m, &it->second.v}) {
      Param p(np.param->shape);
      p.value = *which;
      store.push_back(std::move(p));
    }
  }
  std::size_t k = 0;
  for (const auto& np : params) {
    const auto it = state_.find(np.param);
    if (it == state_.end() || it->second.m.size() == 0) continue;
    out.push_back({"adamw.m." + np.name, &store[k++]});
    out.push_back({"adamw.v." + np.name, &store[k++]});
  }
  write_safetensors(path, out, {{"adamw.t", std::to_string(t_)}});
}

void AdamW::restore_state(const std::filesystem::path& path, const ParamList& params) {
  const SafetensorsFile f = SafetensorsFile::load(path);
  const auto t = f.metadata().find("adamw.t");
  if (t == f.metadata().end()) throw ModelError(ErrorKind::kCorrupt, path.string() + ": no adamw.t");
  t_ = std::stoll(t->second);
  state_.clear();
  for (const auto& np : params) {
    if (!f.contains("adamw.m." + np.name)) continue;
    Param m(np.param->shape), v(np.param->shape);
    f.read_into("adamw.m." + np.name, m);
    f.read_into("adamw.v." + np.name, v);
    state_[np.param] = {std::move(m.value), std::move(v.value)};
  }
}

float CosineSchedule::lr(int64_t step) const {
  if (warmup_steps > 0 && step < warmup_steps)
    return base_lr * static_cast<float>(step + 1) / static_cast<float>(warmup_steps);
  const int64_t span = total_steps - warmup_steps;
  if (span <= 0 || step >= total_steps) return min_lr;
  const double progress = static_cast<double>(step - warmup_steps) / static_cast<double>(span);
  return min_lr + static_cast<float>(0.5 * (1.0 + std::cos(M_PI * progress))) * (base_lr - min_lr);
}

double clip_grad_norm(const ParamList& params, double max_norm) {
  double sq = 0.0;
  for (const auto& np : params)
    if (np.param->requires_grad) sq += np.param->grad.cast<double>().squaredNorm();
  const double norm = std::sqrt(sq);
  if (norm > max_norm && norm > 0.0) {
    const float f = static_cast<float>(max_norm / (norm + 1e-6));
    for (const auto& np : params)
      if (np.param->requires_grad) np.param->grad *= f;
  }
  return norm;
}

EarlyStopping::EarlyStopping(int patience, double min_delta)
    : patience_(patience), min_delta_(min_delta) {}

bool EarlyStopping::update(double val_loss) {
  ++epoch_;
  improved_ = val_loss < best_ - min_delta_;
  if (improved_) {
    best_ = val_loss;
    best_epoch_ = epoch_;
    bad_epochs_ = 0;
  } else {
    ++bad_epochs_;
  }
  return bad_epochs_ >= patience_;
}

}  // namespace olivia::model
