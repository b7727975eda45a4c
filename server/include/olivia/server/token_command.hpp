// `oliviad token create|list|revoke`: manage API tokens in the store.
#pragma once

#include <string>
#include <vector>

namespace olivia::server {
int run_token_command(const std::vector<std::string>& args);
}
