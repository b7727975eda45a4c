// `olivia eval`: closed-loop evaluation of planners in the synthetic world
// (sim/harness.hpp), printing a Table I-shaped table and optionally JSON.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "command.hpp"
#include "remote.hpp"
#include "olivia/model/tensor.hpp"
#include "tables.hpp"
#include "olivia/sim/baselines.hpp"
#include "olivia/sim/harness.hpp"
#include "olivia/sim/metrics.hpp"
#include "olivia/sim/scenarios.hpp"

namespace olivia::cli {
namespace {

using sim::EpisodeMetrics;

struct EvalArgs {
  std::vector<std::string> planners{"expert"};
  std::string scenario = "paper4";
  std::string seeds;          // "A..B" or "A"; default 0..9 (1000..1009 with --table1/--table2)
  unsigned long long trials = 0;  // --trials N: seeds A..A+N-1
  unsigned long long seed_first = 0, seed_last = 9;
  std::string json_path;  // "-" for stdout
  std::string model_dir;
  std::string server;      // --server URL: the "server" planner drives the robot through it
  std::string controller;  // follower | nc (model and server planners)
  bool shield = false;     // the safety shield (model and server planners)
  int jobs = 2;
  bool no_compare = false;
  TablesArgs tables;       // --table1 | --table2 and their flags
};

nlohmann::json to_json(const EpisodeMetrics& m) {
  nlohmann::json j = {{"scenario", m.scenario},   {"seed", m.seed},
                      {"planner", m.planner},     {"success", m.success},
                      {"collision", m.collision}, {"timeout", m.timeout},
                      {"time_to_goal", m.time_to_goal}, {"path_length_ratio", m.path_length_ratio},
                      {"jerk", m.jerk},           {"psv_025", m.psv_025},
                      {"psv_050", m.psv_050},     {"min_gap", m.min_gap},
                      {"min_obstacle_gap", m.min_obstacle_gap},
                      {"mse", m.mse},             {"hausdorff", m.hausdorff},
                      {"plans", m.plans}};
  if (m.collision) {
    j["collided_with"] = m.collided_with;
    j["collision_time"] = m.collision_time;
    j["collision_at"] = {m.collision_x, m.collision_y};
    j["collision_route_s_d"] = {m.collision_s, m.collision_d};
  }
  if (m.has_reference) {
    j["ade"] = m.ade;
    j["fde"] = m.fde;
  }
  return j;
}

// The replay families' reference row: a point walking straight from the real
// walker's start to its goal at 1.2 m/s (metrics.hpp, straight_line_error).
constexpr double kReferenceSpeed = 1.2;
constexpr const char* kReferenceRow = "straight_1.2 (reference)";

struct ReferenceRow {
  std::vector<double> ade, fde;
  nlohmann::json walkers = nlohmann::json::array();
};

ReferenceRow straight_line_row(const std::string& family, unsigned long long first,
                               unsigned long long last) {
  ReferenceRow row;
  for (unsigned long long s = first; s <= last; ++s) {
    const sim::World w = sim::make_world(family, s);
    const sim::DisplacementError e = sim::straight_line_error(w.info().reference, kReferenceSpeed);
    row.ade.push_back(e.ade);
    row.fde.push_back(e.fde);
    row.walkers.push_back(
        {{"seed", s}, {"walker", w.info().reference_name}, {"ade", e.ade}, {"fde", e.fde}});
  }
  return row;
}

struct Job {
  std::string planner, scenario;
  unsigned long long seed;
};

int run_eval(const EvalArgs& a) {
  const auto families = sim::expand_families(a.scenario);
  sim::PlannerOptions opts;
  if (!a.model_dir.empty()) opts["model"] = a.model_dir;
  if (!a.server.empty()) opts["server"] = a.server;
  if (!a.controller.empty()) opts["controller"] = a.controller;
  if (a.shield) opts["shield"] = "on";
  // The server planner's token: the global --token-file / --token / OLIVIA_TOKEN.
  if (!a.server.empty()) {
    const std::string token = global_token();
    if (!token.empty()) opts["token"] = token;
  }
  const auto known = sim::planner_names();
  for (const auto& p : a.planners) {
    if (std::find(known.begin(), known.end(), p) == known.end()) {
      if (p == "model")
        throw Error(ErrorKind::kInvalidArgument,
                    "the 'model' planner is not registered in this build (it registers itself "
                    "with olivia::sim::register_planner(\"model\", ...); pass --model DIR)");
      sim::make_planner(p, opts);  // throws with the list of known planners
    }
  }
  std::vector<Job> jobs;
  for (const auto& p : a.planners)
    for (const auto& f : families)
      for (unsigned long long s = a.seed_first; s <= a.seed_last; ++s) jobs.push_back({p, f, s});
  std::vector<EpisodeMetrics> results(jobs.size());
  std::atomic<std::size_t> next{0};
  std::mutex err_mu;
  std::string first_error;
  sim::HarnessConfig cfg;
  cfg.compare_with_expert = !a.no_compare;
  const auto worker = [&]() {
    for (;;) {
      const std::size_t i = next.fetch_add(1);
      if (i >= jobs.size()) return;
      try {
        auto planner = sim::make_planner(jobs[i].planner, opts);
        results[i] = sim::run_episode(jobs[i].scenario, jobs[i].seed, *planner, cfg);
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(err_mu);
        if (first_error.empty()) first_error = e.what();
        next = jobs.size();
      }
      if (isatty(2)) std::fprintf(stderr, "\r%zu/%zu episodes", std::min(i + 1, jobs.size()), jobs.size());
    }
  };
  std::vector<std::thread> threads;
  // Episodes run in parallel: each keeps its model's matrix products on its own thread
  // (an OpenMP team per job oversubscribes the cores; measured 10x slower on 2 cores).
  if (a.jobs > 1) model::set_num_threads(1);
  for (int t = 0; t < a.jobs; ++t) threads.emplace_back(worker);
  for (auto& t : threads) t.join();
  if (isatty(2)) std::fprintf(stderr, "\n");
  if (!first_error.empty()) throw Error(ErrorKind::kInternal, first_error);

  // Aggregate per (scenario, planner).
  std::map<std::pair<std::string, std::string>, std::vector<const EpisodeMetrics*>> by;
  for (std::size_t i = 0; i < jobs.size(); ++i) by[{jobs[i].scenario, jobs[i].planner}].push_back(&results[i]);
  nlohmann::json summary = nlohmann::json::array();
  nlohmann::json references = nlohmann::json::array();
  // Families with a reference path (the replays of real walkers) add ADE/FDE columns
  // and a reference row; without one the table is as it always was.
  bool with_ref = false;
  for (const auto& f : families) with_ref = with_ref || sim::is_replay(f);
  const int pw = with_ref ? static_cast<int>(std::string(kReferenceRow).size()) : 13;
  std::printf("%-30s %-*s %5s %5s %11s %11s %11s %11s %11s %6s %6s", "scenario", pw, "planner", "succ",
              "coll", "MSE", "Haus", "PSV0.25 s", "PSV0.5 s", "time s", "len", "jerk");
  if (with_ref) std::printf(" %11s %11s", "ADE m", "FDE m");
  std::printf("\n");
  const auto fmt = [](const sim::MeanStd& m) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.3f±%.3f", m.mean, m.stddev);
    return std::string(buf);
  };
  const auto ms = [](const std::vector<double>& v) {
    const auto m = sim::mean_std(v);
    return nlohmann::json{{"mean", m.mean}, {"std", m.stddev}};
  };
  for (const auto& f : families) {
    const bool has_ref = sim::is_replay(f);
    for (const auto& p : a.planners) {
      const auto& eps = by[{f, p}];
      std::vector<double> mse, haus, psv25, psv50, time, len, jerk, ade, fde;
      int succ = 0, coll = 0;
      for (const auto* m : eps) {
        succ += m->success;
        coll += m->collision;
        mse.push_back(m->mse);
        haus.push_back(m->hausdorff);
        psv25.push_back(m->psv_025);
        psv50.push_back(m->psv_050);
        time.push_back(m->time_to_goal);
        len.push_back(m->path_length_ratio);
        jerk.push_back(m->jerk);
        if (m->has_reference) {
          ade.push_back(m->ade);
          fde.push_back(m->fde);
        }
      }
      const double n = std::max<std::size_t>(1, eps.size());
      std::printf("%-30s %-*s %4.0f%% %4.0f%% %11s %11s %11s %11s %11s %6.2f %6.2f", f.c_str(), pw,
                  p.c_str(), 100.0 * succ / n, 100.0 * coll / n, fmt(sim::mean_std(mse)).c_str(),
                  fmt(sim::mean_std(haus)).c_str(), fmt(sim::mean_std(psv25)).c_str(),
                  fmt(sim::mean_std(psv50)).c_str(), fmt(sim::mean_std(time)).c_str(),
                  sim::mean_std(len).mean, sim::mean_std(jerk).mean);
      if (with_ref && has_ref)
        std::printf(" %11s %11s", fmt(sim::mean_std(ade)).c_str(), fmt(sim::mean_std(fde)).c_str());
      else if (with_ref)
        std::printf(" %11s %11s", "-", "-");
      std::printf("\n");
      nlohmann::json row = {{"scenario", f},       {"planner", p},          {"episodes", eps.size()},
                            {"success_rate", succ / n}, {"collision_rate", coll / n},
                            {"mse", ms(mse)},      {"hausdorff", ms(haus)}, {"psv_025", ms(psv25)},
                            {"psv_050", ms(psv50)}, {"time_to_goal", ms(time)},
                            {"path_length_ratio", ms(len)}, {"jerk", ms(jerk)}};
      if (has_ref) {
        row["ade"] = ms(ade);
        row["fde"] = ms(fde);
      }
      summary.push_back(row);
    }
    if (!has_ref) continue;
    const ReferenceRow ref = straight_line_row(f, a.seed_first, a.seed_last);
    std::printf("%-30s %-*s %5s %5s %11s %11s %11s %11s %11s %6s %6s %11s %11s\n", f.c_str(), pw,
                kReferenceRow, "-", "-", "-", "-", "-", "-", "-", "-", "-",
                fmt(sim::mean_std(ref.ade)).c_str(), fmt(sim::mean_std(ref.fde)).c_str());
    references.push_back({{"scenario", f}, {"name", "straight_1.2"}, {"speed", kReferenceSpeed},
                          {"episodes", ref.ade.size()}, {"ade", ms(ref.ade)}, {"fde", ms(ref.fde)},
                          {"walkers", ref.walkers}});
  }
  if (!a.json_path.empty()) {
    nlohmann::json episodes = nlohmann::json::array();
    for (const auto& m : results) episodes.push_back(to_json(m));
    nlohmann::json doc = {{"summary", summary}, {"episodes", episodes}};
    if (!references.empty()) doc["references"] = references;
    if (a.json_path == "-") {
      std::cout << doc.dump(2) << "\n";
    } else {
      std::ofstream out(a.json_path);
      if (!out) throw Error(ErrorKind::kIo, "cannot write " + a.json_path);
      out << doc.dump(2) << "\n";
    }
  }
  return kExitOk;
}

constexpr const char* kFooter =
    "Runs each planner on each scenario family and seed in the closed-loop harness:\n"
    "the planner re-plans at its own rate, a unicycle follower tracks its plan within\n"
    "Jackal-like limits (v <= 1 m/s, |omega| <= 1.5 rad/s), people react to the robot.\n"
    "Prints mean±std per scenario and planner: success and collision rates, open-loop\n"
    "MSE (m^2) and Hausdorff (m) against the expert at every re-plan, PSV (s) at 0.25 m\n"
    "and 0.5 m, time, path-length ratio and jerk (m/s^3). In --json each episode also\n"
    "has min_gap / min_obstacle_gap (m, closest approach to a person / an obstacle) and,\n"
    "when it collided, collided_with (person or obstacle), collision_time (s),\n"
    "collision_at (world x, y) and collision_route_s_d (m along the route, m off it).\n\n"
    "Replays of real pedestrians (--scenario replay, the recordings' test part, or\n"
    "replay_train; not in `all`): the robot replaces one real walker among the others,\n"
    "who do not react; ADE and FDE (m) of its path against the walker's real one are\n"
    "added, with the reference row \"straight_1.2 (reference)\": a point walking\n"
    "straight from the walker's start to its goal at 1.2 m/s. In --json: per-episode\n"
    "\"ade\"/\"fde\", and \"references\" with the chosen walker of each seed.\n\n"
    "planners: expert, expert_blind (the expert without camera-only cues), straight,\n"
    "          dwa_social, cv_dwa, social_force; model (with --model DIR) when a model\n"
    "          adapter has registered itself; server (with --server URL, the default\n"
    "          planner then): the robot driven through a running oliviad at 5 Hz\n"
    "          (camera PNG, LiDAR, goal and odometry in; the plan back; token from the\n"
    "          global --token-file / --token / $OLIVIA_TOKEN). --controller nc applies the\n"
    "          planner's own command instead of tracking its trajectory; --shield turns the\n"
    "          safety shield on. eval's --server goes after `eval` (before it, it is the\n"
    "          global flag of the remote commands).\n"
    "olivia eval --table1|--table2 [flags of `olivia tables`]: the paper's tables\n"
    "          (--seeds then defaults to 1000..1009, --model to model/default).";

int run(EvalArgs a, const CLI::App* sub) {
  if (a.tables.table1 || a.tables.table2) {
    for (const char* flag : {"--planner", "--scenario", "--trials", "--json", "--server", "--controller", "--shield",
                             "--no-compare"})
      if (sub->get_option(flag)->count() > 0)
        usage_error(std::string(flag) + " is not a flag of --table1/--table2 (see olivia tables --help)");
    if (!a.seeds.empty()) a.tables.seeds = a.seeds;
    if (!a.model_dir.empty()) a.tables.model = a.model_dir;
    a.tables.jobs = a.jobs;
    return run_tables(a.tables);
  }
  for (const char* flag : {"--ablation", "--zeroed-ablations", "--held-out", "--buffer", "--llu-steps", "--llu-lr"})
    if (sub->get_option(flag)->count() > 0) usage_error(std::string(flag) + " needs --table1 or --table2");
  if (!a.seeds.empty()) {
    const SeedRange r = parse_seed_range(a.seeds);
    a.seed_first = r.first;
    a.seed_last = r.last;
  }
  if (a.trials > 0) a.seed_last = a.seed_first + a.trials - 1;
  if (!a.server.empty() && sub->get_option("--planner")->count() == 0) a.planners = {"server"};
  return run_eval(a);
}

void setup(CLI::App& root) {
  auto a = std::make_shared<EvalArgs>();
  CLI::App* sub = root.add_subcommand("eval", "closed-loop evaluation of planners in the synthetic world");
  sub->footer(kFooter);
  sub->add_option("--planner,--planners", a->planners, "planners, comma-separated")
      ->delimiter(',')
      ->type_name("P[,P...]");
  sub->add_option("--scenario", a->scenario, "families F[,F...], paper4, all, train, held_out or replay")
      ->type_name("F[,F...]");
  sub->add_option("--seeds", a->seeds, "seeds A..B or one seed (default 0..9)")
      ->check(seed_range_check())
      ->type_name("A..B");
  sub->add_option("--trials", a->trials, "N seeds from the first of --seeds")
      ->check(CLI::Range(1ULL, 1000000000ULL))
      ->default_str("")
      ->type_name("N");
  sub->add_option("--json", a->json_path, "also write the episodes and the summary as JSON to FILE (none or '-': stdout)")
      ->expected(0, 1)
      ->type_name("[FILE]");
  sub->add_option("--jobs", a->jobs, "episodes in parallel")->check(CLI::Range(1, 1024))->type_name("N");
  sub->add_option("--model", a->model_dir, "the model planner's model directory")
      ->check(existing_dir())
      ->type_name("DIR");
  sub->add_option("--server", a->server, "the server planner's oliviad (and the default planner then)")
      ->type_name("URL");
  sub->add_option("--controller", a->controller, "how the model and server planners' plans are followed")
      ->check(CLI::IsMember({"follower", "nc"}))
      ->type_name("C");
  sub->add_flag("--shield", a->shield, "turn the safety shield on (model and server planners)");
  sub->add_flag("--no-compare", a->no_compare, "skip the open-loop comparison with the expert at every re-plan");
  add_tables_options(sub, a->tables, false);
  on_run(sub, [a, sub] {
    EvalArgs copy = *a;
    if (sub->get_option("--json")->count() > 0 && copy.json_path.empty()) copy.json_path = "-";
    return run(copy, sub);
  });
}

}  // namespace

OLIVIA_CLI_COMMAND("eval", setup);

}  // namespace olivia::cli
