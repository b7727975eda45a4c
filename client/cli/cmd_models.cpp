// olivia models: versions with their metrics; activate (hot swap, also rollback).
#include <iostream>

#include "command.hpp"
#include "remote.hpp"

namespace olivia::cli {
namespace {

std::string metric_summary(const nlohmann::json& m) {
  std::string out;
  for (const auto& [k, v] : m.items()) {
    if (!v.is_number()) continue;
    if (!out.empty()) out += " ";
    out += k + "=" + fixed(v.get<double>(), 4);
    if (out.size() > 60) break;
  }
  return out.empty() ? "-" : out;
}

std::vector<std::string> row(const client::Model& m) {
  return {m.active ? "*" : "", m.version, m.parent.value_or("-"), m.created_at, metric_summary(m.metrics)};
}
const std::vector<std::string> kHeader = {"ACTIVE", "VERSION", "PARENT", "CREATED", "METRICS"};

int run(const std::vector<std::string>& args) {
  if (args.empty()) usage_error("models needs a subcommand: list, get, activate");
  const std::string sub = args[0];
  const std::vector<std::string> rest(args.begin() + 1, args.end());
  return run_remote("models " + sub, rest, [&](Args& a, Remote& r) -> int {
    auto pos = a.positional();
    client::Api api(r.config);
    if (sub == "list") {
      if (!pos.empty()) usage_error("models list takes no arguments");
      auto models = api.list_models();
      if (r.json) {
        nlohmann::json raw = nlohmann::json::array();
        for (const auto& m : models) raw.push_back(m.raw);
        print_json({{"models", raw}});
        return kExitOk;
      }
      std::vector<std::vector<std::string>> rows;
      for (const auto& m : models) rows.push_back(row(m));
      print_table(kHeader, rows);
      return kExitOk;
    }
    if (sub == "get" || sub == "activate") {
      if (pos.size() != 1) usage_error("models " + sub + " needs one version");
      auto m = sub == "get" ? api.get_model(pos[0]) : api.activate_model(pos[0]);
      if (r.json) {
        print_json(m.raw);
      } else {
        print_table(kHeader, {row(m)});
        if (sub == "get" && !m.card.empty()) std::cout << "card: " << m.card.dump(2) << '\n';
        if (sub == "activate") std::cout << "active version: " << m.version << '\n';
      }
      return kExitOk;
    }
    usage_error("models: unknown subcommand '" + sub + "'");
  });
}

}  // namespace

OLIVIA_CLI_COMMAND("models", "model versions: list, get, activate (hot swap or rollback)",
                   std::string("usage: olivia models list\n"
                               "       olivia models get VERSION\n"
                               "       olivia models activate VERSION   (operator role)\n") +
                       kRemoteFlagsHelp,
                   run);

}  // namespace olivia::cli
