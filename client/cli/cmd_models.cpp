// olivia models: versions with their metrics; activate (hot swap, also rollback).
#include <iostream>
#include <memory>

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

struct ModelsArgs {
  bool json = false;
  std::string version;
};

int list(const ModelsArgs& a) {
  return run_remote("models list", a.json, [&](Remote& r) -> int {
    client::Api api(r.config);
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
  });
}

int one(const std::string& sub, const ModelsArgs& a) {
  return run_remote("models " + sub, a.json, [&](Remote& r) -> int {
    client::Api api(r.config);
    auto m = sub == "get" ? api.get_model(a.version) : api.activate_model(a.version);
    if (r.json) {
      print_json(m.raw);
    } else {
      print_table(kHeader, {row(m)});
      if (sub == "get" && !m.card.empty()) std::cout << "card: " << m.card.dump(2) << '\n';
      if (sub == "activate") std::cout << "active version: " << m.version << '\n';
    }
    return kExitOk;
  });
}

void setup(CLI::App& root) {
  auto a = std::make_shared<ModelsArgs>();
  CLI::App* models = root.add_subcommand("models", "model versions: list, get, activate (hot swap or rollback)");
  models->require_subcommand(1);
  models->footer(kRemoteFooter);
  CLI::App* ls = models->add_subcommand("list", "the model versions with their metrics; * marks the active one");
  add_json_flag(ls, a->json);
  on_run(ls, [a] { return list(*a); });
  CLI::App* get = models->add_subcommand("get", "one version with its model card");
  CLI::App* act = models->add_subcommand("activate", "make VERSION the active model (operator role; also a rollback)");
  for (CLI::App* sub : {get, act}) {
    sub->add_option("VERSION", a->version, "model version, e.g. v0002")->required();
    add_json_flag(sub, a->json);
    on_run(sub, [a, name = sub->get_name()] { return one(name, *a); });
  }
}

}  // namespace

OLIVIA_CLI_COMMAND("models", setup);

}  // namespace olivia::cli
