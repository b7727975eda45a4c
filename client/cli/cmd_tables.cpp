// `olivia tables --table1 | --table2`: the paper's two tables in the closed-loop
// harness on held-out seeds (never the training seeds).
//   Table I:  the four paper scenarios x {OLiVia-Nav, dwa_social, cv_dwa} x {MSE,
//             Hausdorff, PSV(0.25 m)}.
//   Table II: OLiVia-Nav and its ablations (models trained with that input zeroed),
//             each before and after one LLU update (Eq. 4 on F_I and F_T, TPN/TSM
//             frozen, |B| = 50), on a held-out scenario family. The update is the
//             daemon's llu_update: model::llu_update with the same FineTuneSettings
//             (model/finetune.hpp), and the daemon's quality gate is reported.
// `olivia eval --table1 | --table2` runs the same (tables.hpp).
#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <memory>
#include <cstdio>
#include <iostream>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include "command.hpp"
#include "tables.hpp"
#include "olivia/model/error.hpp"
#include "model_planner.hpp"
#include "olivia/model/finetune.hpp"
#include "olivia/sim/baselines.hpp"
#include "olivia/sim/camera.hpp"
#include "olivia/sim/expert.hpp"
#include "olivia/sim/metrics.hpp"
#include "olivia/sim/scenarios.hpp"
#include "olivia/sim/teacher.hpp"
#include "train_stages.hpp"

namespace olivia::cli {
namespace {

// TablesArgs with the seed range and the ablations parsed.
struct Tables {
  const TablesArgs& a;
  unsigned long long seed_first, seed_last;
  std::vector<std::pair<std::string, std::string>> ablations;  // label, dir
};

struct Row {
  double mse = 0, hd = 0, psv = 0, success = 0;
  int n = 0;
  // With a shadow planner (run_many's `shadow`): its open-loop errors against the same
  // expert plans at the same re-plans, on the states the driving planner visited.
  double shadow_mse = 0, shadow_hd = 0;
};

using Factory = std::function<std::unique_ptr<sim::Planner>()>;

// Drives with `driver` and, at every re-plan, also asks `shadow` (whose plans are never
// followed) and scores both against the same expert plan: a paired comparison of two
// planners on identical states. The expert plan is computed as the harness computes its
// own (the same ExpertConfig, the previous plan carried over), so the driver's figures
// are the harness's.
class ShadowPlanner : public sim::Planner {
 public:
  ShadowPlanner(std::unique_ptr<sim::Planner> driver, std::unique_ptr<sim::Planner> shadow)
      : driver_(std::move(driver)), shadow_(std::move(shadow)) {}
  std::string name() const override { return driver_->name(); }
  double rate_hz() const override { return driver_->rate_hz(); }
  void reset() override {
    driver_->reset();
    shadow_->reset();
    have_prev_ = false;
    sum_mse_ = sum_hd_ = 0;
    plans_ = 0;
  }
  sim::PlannerOutput plan(const sim::World& world) override {
    const sim::PlannerOutput out = driver_->plan(world);
    const sim::PlannerOutput other = shadow_->plan(world);
    const sim::ExpertPlan e = sim::expert_plan(world, sim::HarnessConfig{}.expert, have_prev_ ? &prev_ : nullptr);
    prev_ = e;
    have_prev_ = true;
    sum_mse_ += sim::trajectory_mse(other.trajectory, e.trajectory);
    sum_hd_ += sim::trajectory_hausdorff(other.trajectory, e.trajectory);
    ++plans_;
    return out;
  }
  double mse() const { return plans_ ? sum_mse_ / plans_ : 0; }
  double hausdorff() const { return plans_ ? sum_hd_ / plans_ : 0; }

 private:
  std::unique_ptr<sim::Planner> driver_, shadow_;
  sim::ExpertPlan prev_;
  bool have_prev_ = false;
  double sum_mse_ = 0, sum_hd_ = 0;
  int plans_ = 0;
};

Row run_many(const std::string& family, const Factory& make, const Tables& t, const Factory& shadow = nullptr) {
  const TablesArgs& a = t.a;
  std::vector<sim::EpisodeMetrics> ms(t.seed_last - t.seed_first + 1);
  std::vector<std::pair<double, double>> shadow_errors(ms.size());
  std::atomic<std::size_t> next{0};
  std::mutex mu;
  std::string err;
  auto work = [&] {
    for (std::size_t i; (i = next++) < ms.size();) {
      try {
        if (shadow) {
          ShadowPlanner p(make(), shadow());
          ms[i] = sim::run_episode(family, t.seed_first + i, p);
          shadow_errors[i] = {p.mse(), p.hausdorff()};
        } else {
          auto p = make();
          ms[i] = sim::run_episode(family, t.seed_first + i, *p);
        }
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> l(mu);
        err = e.what();
      }
    }
  };
  std::vector<std::thread> ts;
  for (int t = 0; t < std::max(1, a.jobs); ++t) ts.emplace_back(work);
  for (auto& t : ts) t.join();
  if (!err.empty()) throw Error(ErrorKind::kInternal, family + ": " + err);
  Row r;
  for (std::size_t i = 0; i < ms.size(); ++i) {
    const auto& m = ms[i];
    r.mse += m.mse;
    r.hd += m.hausdorff;
    r.psv += m.psv_025;
    r.success += m.success ? 1 : 0;
    r.shadow_mse += shadow_errors[i].first;
    r.shadow_hd += shadow_errors[i].second;
    ++r.n;
  }
  if (r.n) {
    r.mse /= r.n;
    r.hd /= r.n;
    r.psv /= r.n;
    r.success /= r.n;
    r.shadow_mse /= r.n;
    r.shadow_hd /= r.n;
  }
  return r;
}

std::string fmt(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.3f", v);
  return b;
}

int table1(const Tables& t) {
  const TablesArgs& a = t.a;
  auto pipe = model::Pipeline::load(a.model);
  std::vector<std::pair<std::string, Factory>> planners = {
      {"OLiVia-Nav", [&] { return make_model_planner(pipe, false, "model"); }},
      {"dwa_social", [] { return sim::make_planner("dwa_social"); }},
      {"cv_dwa", [] { return sim::make_planner("cv_dwa"); }}};
  std::cout << "| scenario | method | MSE (m²) | Hausdorff (m) | PSV ≤0.25 m (s) | success |\n"
               "|---|---|---|---|---|---|\n";
  for (const auto& fam : sim::paper_families())
    for (const auto& [name, make] : planners) {
      const double t0 = now_seconds();
      const Row r = run_many(fam, make, t);
      std::cout << "| " << fam << " | " << name << " | " << fmt(r.mse) << " | " << fmt(r.hd) << " | "
                << fmt(r.psv) << " | " << fmt(r.success) << " |" << std::endl;
      std::cerr << fam << " " << name << ": " << static_cast<int>(now_seconds() - t0) << " s\n";
    }
  return kExitOk;
}

struct Buffer {
  std::vector<float> images;  // (B, 3, R, R)
  std::vector<std::string> captions;
  int n = 0;
};

// The LLU buffer: |B| frames of the held-out family (expert-driven episodes on
// seeds from buffer_seed, disjoint from the test seeds), each with the teacher's caption.
Buffer make_buffer(const model::Pipeline& p, const TablesArgs& a) {
  Buffer b;
  for (unsigned long long s = a.buffer_seed; b.n < a.buffer && s < a.buffer_seed + 200; ++s) {
    auto planner = sim::make_planner("expert");
    int step = 0;
    sim::HarnessConfig hc;
    hc.compare_with_expert = false;
    sim::run_episode(a.held_out, s, *planner, hc, [&](const sim::World& w, const sim::PlannerOutput&) {
      if (b.n >= a.buffer || step++ % 10 != 0) return;
      const sim::ExpertPlan plan = sim::expert_plan(w);
      const sim::RgbImage img = sim::render_camera(w.scene());
      const auto chw = model::preprocess_rgb(img.rgb.data(), img.width, img.height, p.preprocess_config());
      b.images.insert(b.images.end(), chw.begin(), chw.end());
      b.captions.push_back(sim::make_captions(w.scene(), plan.action, s * 7919ULL + step).long_text);
      ++b.n;
    });
  }
  return b;
}

// One LLU update (paper IV-E, Eq. 4) exactly as the daemon's llu_update job runs it
// (model::llu_update, the same settings): F_I and F_T fine-tuned on the buffer with the
// SIT loss (negatives = the buffer's captions, temperature from logit_scale, frozen),
// then D_T rebuilt with the new F_T over the old bank plus the buffer's captions. The
// daemon's quality gate (no probe set here: nothing was trained on before) is printed;
// the daemon would not ship an update that fails it.
std::shared_ptr<const model::Pipeline> llu_update(const model::Pipeline& p, const Buffer& b, const TablesArgs& a) {
  auto clip = std::make_shared<model::ClipModel>(p.clip());
  model::CaptionedImages batch;
  batch.images = b.images;
  batch.long_tokens = p.tokenize(b.captions);
  batch.n = b.n;
  const model::RetrievalScore before = model::evaluate_retrieval(*clip, batch);
  // The daemon's anchor: the batch's own frames (and its probe set, empty here).
  const model::LluAnchor anchor = model::make_llu_anchor(*clip, batch, {}, 0);
  model::llu_update(
      *clip, batch, a.llu, [](int step, double loss) { std::cerr << "llu step " << step << " SIT loss " << loss << "\n"; },
      &anchor);
  const model::RetrievalScore after = model::evaluate_retrieval(*clip, batch);
  const model::LluGate gate = model::llu_gate(before, after, {}, {}, 0, a.llu);
  std::cerr << "llu gate " << (gate.passed() ? "passed" : "REJECTED (" + gate.reason() + ")") << ": loss "
            << before.loss << " -> " << after.loss << ", top-1 " << before.top1 << " -> " << after.top1 << "\n";
  std::vector<std::string> bank = p.bank().captions();
  bank.insert(bank.end(), b.captions.begin(), b.captions.end());
  return model::Pipeline::from_parts(clip, p.tokenizer(), p.tpn(), p.tsm(), p.config(), bank);
}

// The full model with one input zeroed at inference (an ablation that is not retrained).
std::shared_ptr<const model::Pipeline> zeroed(const std::shared_ptr<const model::Pipeline>& p, const std::string& what) {
  model::PipelineConfig c = p->config();
  if (what == "image") c.inputs.zero_image = true;
  if (what == "text") c.inputs.zero_text = true;
  if (what == "lidar") c.inputs.zero_lidar = true;
  return model::Pipeline::from_parts(std::make_shared<model::ClipModel>(p->clip()), p->tokenizer(), p->tpn(),
                                     p->tsm(), c, p->bank().captions());
}

int table2(const Tables& t) {
  const TablesArgs& a = t.a;
  using Loader = std::function<std::shared_ptr<const model::Pipeline>()>;
  std::vector<std::pair<std::string, Loader>> models = {{"OLiVia-Nav", [&] { return model::Pipeline::load(a.model); }}};
  for (const auto& [label, dir] : t.ablations) models.emplace_back(label, [dir = dir] { return model::Pipeline::load(dir); });
  if (a.zeroed_ablations) {
    for (const auto& [label, what] : std::vector<std::pair<std::string, std::string>>{
             {"w/o E_I (zeroed)", "image"}, {"w/o E_T (zeroed)", "text"}, {"w/o E_L (zeroed)", "lidar"}})
      models.emplace_back(label, [&a, what = what] { return zeroed(model::Pipeline::load(a.model), what); });
  }
  std::cout << "Held-out family: " << a.held_out << ", seeds " << t.seed_first << ".." << t.seed_last
            << "; LLU buffer |B| = " << a.buffer << " frames from seeds " << a.buffer_seed << "+\n\n"
            << "MSE and Hausdorff: open-loop against the expert at every re-plan of each planner's own\n"
               "closed-loop path; \"same states\": the updated model asked at the re-plans of the model\n"
               "before the update (its plans not followed), a paired comparison of the two.\n\n"
            << "| model | MSE before | MSE after LLU | MSE after, same states | Hausdorff before | Hausdorff after | "
               "Hausdorff after, same states | PSV before | PSV after |\n"
               "|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& [label, load] : models) {
    auto before = load();
    const Buffer buf = make_buffer(*before, a);
    auto after = llu_update(*before, buf, a);
    const Row r0 = run_many(
        a.held_out, [&] { return make_model_planner(before, false, "model"); }, t,
        [&] { return make_model_planner(after, false, "model"); });
    const Row r1 = run_many(a.held_out, [&] { return make_model_planner(after, false, "model"); }, t);
    std::cout << "| " << label << " | " << fmt(r0.mse) << " | " << fmt(r1.mse) << " | " << fmt(r0.shadow_mse)
              << " | " << fmt(r0.hd) << " | " << fmt(r1.hd) << " | " << fmt(r0.shadow_hd) << " | " << fmt(r0.psv)
              << " | " << fmt(r1.psv) << " |" << std::endl;
  }
  return kExitOk;
}

}  // namespace

int run_tables(const TablesArgs& a) {
  if (!a.table1 && !a.table2) usage_error("give --table1 or --table2");
  const SeedRange seeds = parse_seed_range(a.seeds);
  Tables t{a, seeds.first, seeds.last, {}};
  for (const auto& s : a.ablations) {
    const auto eq = s.find('=');
    t.ablations.emplace_back(s.substr(0, eq), s.substr(eq + 1));
  }
  model::set_num_threads(1);
  if (a.table1) table1(t);
  if (a.table2) table2(t);
  return kExitOk;
}

void add_tables_options(CLI::App* app, TablesArgs& a, bool shared) {
  const std::string group = "tables (--table1, --table2)";
  app->add_flag("--table1", a.table1, "Table I: the paper scenarios x {OLiVia-Nav, dwa_social, cv_dwa}")->group(group);
  app->add_flag("--table2", a.table2, "Table II: OLiVia-Nav and ablations before and after one LLU update")
      ->group(group);
  if (shared) {
    app->add_option("--model", a.model, "the full model")->check(existing_dir())->type_name("DIR")->group(group);
    app->add_option("--seeds", a.seeds, "test seeds, held out from training")
        ->check(seed_range_check())
        ->type_name("A..B")
        ->group(group);
    app->add_option("--jobs", a.jobs, "episodes in parallel")->check(CLI::Range(1, 1024))->type_name("N")->group(group);
  }
  app->add_option("--ablation", a.ablations, "a retrained ablation, e.g. 'w/o E_I=DIR' (repeats)")
      ->allow_extra_args(false)
      ->default_str("")
      ->type_name("LABEL=DIR")
      ->check(CLI::Validator(
          [](std::string& s) {
            const auto eq = s.find('=');
            if (eq == std::string::npos || eq == 0) return "needs LABEL=DIR, got '" + s + "'";
            std::error_code ec;
            if (!std::filesystem::is_directory(s.substr(eq + 1), ec)) return "no directory " + s.substr(eq + 1);
            return std::string{};
          },
          "", "ABLATION"))
      ->group(group);
  app->add_flag("--zeroed-ablations", a.zeroed_ablations,
                "add w/o E_I, E_T, E_L: the full model with that input zeroed at inference (not retrained)")
      ->group(group);
  app->add_option("--held-out", a.held_out, "Table II's held-out scenario family")->type_name("FAMILY")->group(group);
  app->add_option("--buffer", a.buffer, "LLU buffer frames |B|")->check(CLI::Range(1, 100000))->type_name("N")->group(group);
  app->add_option("--llu-steps,--llu-epochs", a.llu.llu_steps,
                  "full-batch LLU steps (oliviad --llu-steps; --llu-epochs is the old name)")
      ->check(CLI::Range(0, 1000000))
      ->type_name("N")
      ->group(group);
  app->add_option("--llu-lr", a.llu.lr, "LLU learning rate (oliviad --llu-lr)")->check(at_least(0))->type_name("LR")->group(group);
  app->add_option("--llu-anchor", a.llu.anchor_weight,
                  "LLU anchor weight: keeps the batch frames' E_I where they were (oliviad --llu-anchor)")
      ->check(at_least(0))
      ->type_name("W")
      ->group(group);
}

namespace {

void setup(CLI::App& root) {
  auto a = std::make_shared<TablesArgs>();
  CLI::App* sub = root.add_subcommand("tables", "reproduce the paper's Table I / Table II in the closed-loop harness");
  sub->footer(
      "Seeds are held out from training (training data uses seeds 0..N-1). The LLU is the daemon's\n"
      "llu_update with its defaults. Same as `olivia eval --table1|--table2 ...`.");
  add_tables_options(sub, *a, true);
  on_run(sub, [a] { return run_tables(*a); });
}

}  // namespace

OLIVIA_CLI_COMMAND("tables", setup);

}  // namespace olivia::cli
