// The rebuild_bank job: D_T embedded again with the serving model's F_T (after an
// operator's POST /v1/bank:rebuild, or a text bank that no longer matches), then swapped
// in with the model.
#include "olivia/server/app.hpp"

namespace olivia::server {

nlohmann::json App::run_rebuild_bank(JobContext& ctx) {
  auto m = serving();
  ctx.step(0.1, 0);
  std::lock_guard lock(bank_mu_);
  auto current = model_.get();
  if (!current || current->version != m->version)
    m = current;  // swapped meanwhile: rebuild the new one
  auto bank = bank_for(*m, true);
  publish(m->with_bank(bank));
  ctx.step(1.0, 1);
  return nlohmann::json{{"model_version", m->version}, {"bank_size", bank->size()}};
}

}  // namespace olivia::server
