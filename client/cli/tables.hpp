// The paper's Table I and Table II in the closed-loop harness (cmd_tables.cpp);
// reached as `olivia tables ...` and as `olivia eval --table1|--table2 ...`.
#pragma once

#include <CLI/CLI.hpp>
#include <string>
#include <utility>
#include <vector>

#include "olivia/model/finetune.hpp"

namespace olivia::cli {

struct TablesArgs {
  bool table1 = false, table2 = false;
  std::string model = "model/default";
  std::vector<std::string> ablations;  // "LABEL=DIR"
  bool zeroed_ablations = false;       // w/o E_I, E_T, E_L: the full model with that input zeroed
  std::string seeds = "1000..1009";
  std::string held_out = "yield_to_vulnerable";
  unsigned long long buffer_seed = 500;
  int buffer = 50;
  model::FineTuneSettings llu;  // the daemon's defaults; --llu-lr and --llu-steps override
  int jobs = 2;
};

// Adds the flags of `olivia tables` to `app`. With shared = false, not the ones `olivia
// eval` has under the same name (--model, --seeds, --jobs): eval passes its own.
void add_tables_options(CLI::App* app, TablesArgs& a, bool shared);
int run_tables(const TablesArgs& a);

}  // namespace olivia::cli
