// The paper's Table I and Table II in the closed-loop harness (cmd_tables.cpp);
// reached as `olivia tables ...` and as `olivia eval --table1|--table2 ...`.
#pragma once

#include <string>
#include <vector>

namespace olivia::cli {

int run_tables(const std::vector<std::string>& args);

}  // namespace olivia::cli
