// The learned planner adapter for the closed-loop harness (see model_planner.cpp).
#pragma once

#include <memory>
#include <string>

#include "olivia/model/pipeline.hpp"
#include "olivia/sim/harness.hpp"

namespace olivia::cli {

std::unique_ptr<sim::Planner> make_model_planner(std::shared_ptr<const model::Pipeline> p, bool use_nc,
                                                 const std::string& name, bool shield = false);
// Registers "model" (options: model=DIR, controller=follower|nc, shield=on|off). Idempotent.
void register_model_planner();

}  // namespace olivia::cli
