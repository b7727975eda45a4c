// The rebuild_bank job: D_T embedded again with the serving model's F_T (after an
// operator's POST /v1/bank:rebuild, or a text bank that no longer matches), then swapped
// in with the model.
#include "olivia/server/job_service.hpp"

namespace olivia::server {

nlohmann::json JobService::run_rebuild_bank(JobContext& ctx) {
  ctx.step(0.1, 0);
  const auto m = models_.rebuild_bank();
  ctx.step(1.0, 1);
  return nlohmann::json{{"model_version", m->version}, {"bank_size", m->bank->size()}};
}

}  // namespace olivia::server
