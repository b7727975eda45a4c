// `olivia train`: the three-stage training of paper VI (SC-CLIP on D_SC, TPN on
// D_TPN, TSM on a D_TSM built from the trained TPN's predictions), writing a model
// version directory (ARCHITECTURE.md "A model version") atomically.
#include <chrono>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>

#include "command.hpp"
#include "olivia/model/error.hpp"
#include "olivia/model/bpe_trainer.hpp"
#include "olivia/model/pipeline.hpp"
#include "olivia/model/text_bank.hpp"
#include "train_stages.hpp"

namespace olivia::cli {
namespace {

namespace fs = std::filesystem;

struct TrainArgs {
  std::string data, out, preset = "lite", stage = "all", init, tsm_text = "retrieved";
  unsigned long long seed = 0;
  bool resume = false, keep_checkpoints = false, warm_tpn = false;
  int threads = 2;
  std::size_t max_samples = 0;
  int bank_size = 64;
  int max_tokens = 248;  // training truncates token rows to this (SC-CLIP, E_T of D_TSM)
  std::vector<std::string> zero;  // --zero image|lidar|text|goal (repeats)
  model::InputMask mask;
  StageOptions sc{6, 64, 5e-4f, 0.01f, 3, 0, 0.05f};
  StageOptions tpn{40, 32, 1e-3f, 1e-4f, 6, 0, 0.05f};
  StageOptions tsm{40, 128, 1e-3f, 1e-5f, 8, 0, 0.05f};
};

std::string iso_now() {
  const std::time_t t = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

int run_train(TrainArgs a) {
  for (const auto& z : a.zero) {
    a.mask.zero_image = a.mask.zero_image || z == "image";
    a.mask.zero_lidar = a.mask.zero_lidar || z == "lidar";
    a.mask.zero_text = a.mask.zero_text || z == "text";
    a.mask.zero_goal = a.mask.zero_goal || z == "goal";
  }
  if (a.stage != "all" && a.stage != "sc_clip" && a.init.empty())
    usage_error("--stage " + a.stage + " needs --init MODEL_DIR (the earlier stages)");
  const double t_start = now_seconds();
  model::set_num_threads(a.threads);
  const fs::path out(a.out);
  if (fs::exists(out / "model.safetensors"))
    throw Error(ErrorKind::kConflict, a.out + ": a model version already exists there");
  const fs::path ckpt = out / "checkpoints";
  fs::create_directories(ckpt);
  StageContext ctx{ckpt, a.resume, a.seed};

  // Model parts: from --init (a finished version) or fresh.
  std::shared_ptr<model::ClipModel> clip;
  std::vector<model::BpeMerge> merges;
  model::PipelineConfig pc;
  std::shared_ptr<const model::Pipeline> parent;
  if (!a.init.empty()) {
    parent = model::Pipeline::load(a.init);
    clip = std::make_shared<model::ClipModel>(parent->clip());
    pc = parent->config();
    const std::string text = [&] {
      std::ifstream in(fs::path(a.init) / "merges.txt");
      std::stringstream ss;
      ss << in.rdbuf();
      return ss.str();
    }();
    std::istringstream ls(text);
    std::string line;
    std::getline(ls, line);
    while (std::getline(ls, line)) {
      const auto sp = line.find(' ');
      if (sp != std::string::npos) merges.emplace_back(line.substr(0, sp), line.substr(sp + 1));
    }
  }
  model::ClipConfig cc = clip ? clip->config() : model::ClipConfig::preset(a.preset);
  pc.tpn.embed_dim = pc.tsm.embed_dim = cc.embed_dim;
  pc.inputs = a.mask;
  pc.context_length = std::min(a.max_tokens, cc.context_length);
  std::cerr << "train: loading " << a.data << "\n";
  // --data DIR[,DIR...]: data sets are concatenated (e.g. a train and a val directory).
  TrainData data;
  std::vector<nlohmann::json> dataset_cards;
  {
    std::stringstream ss(a.data);
    std::string dir;
    while (std::getline(ss, dir, ',')) {
      if (dir.empty()) continue;
      TrainData part = load_train_data(dir, cc.image_resolution, pc.tpn, a.threads, a.max_samples);
      dataset_cards.push_back({{"id", fs::path(dir).filename().string()}, {"path", dir},
                               {"hash", part.manifest_hash}, {"samples", part.samples.size()}});
      const int base = static_cast<int>(data.samples.size());
      for (int i : part.train) data.train.push_back(base + i);
      for (int i : part.val) data.val.push_back(base + i);
      for (auto& s : part.samples) data.samples.push_back(std::move(s));
    }
  }
  std::cerr << "train: " << data.train.size() << " train, " << data.val.size() << " val samples ("
            << static_cast<int>(now_seconds() - t_start) << " s)\n";
  if (data.train.empty() || data.val.empty())
    throw Error(ErrorKind::kInvalidArgument, a.data + ": needs both train and val samples");

  nlohmann::json metrics;
  std::vector<std::string> texts;
  for (int i : data.train) {
    texts.push_back(data.samples[i].caption_long);
    texts.push_back(data.samples[i].caption_short);
  }
  if (!clip) {
    model::BpeTrainerOptions bo;
    bo.num_merges = static_cast<std::size_t>(cc.vocab_size - 512 - 2);
    merges = model::train_bpe(texts, bo);
    clip = model::ClipModel::random(cc, a.seed);
  }
  const model::Tokenizer tok(merges);
  if (a.stage == "all" || a.stage == "sc_clip") {
    metrics["sc_clip"] = train_sc_clip(*clip, tok, data, a.sc, ctx, a.max_tokens);
    metrics["sc_clip"].erase("history");
  }
  const model::Mat image_emb = embed_all_images(*clip, data);
  model::Rng rng(a.seed + 17);
  model::Tpn tpn(pc.tpn);
  // --warm-tpn (DAgger rounds): continue from --init's TPN on the aggregated data.
  if (parent && (a.stage == "tsm" || a.warm_tpn)) tpn = parent->tpn();
  else tpn.init(rng);
  if (a.stage == "all" || a.stage == "tpn") {
    metrics["tpn"] = train_tpn(tpn, image_emb, data, a.mask.tpn(), a.tpn, ctx);
    metrics["tpn"].erase("history");
  }
  // D_T seed captions: a seeded random subset of the training long captions.
  std::vector<int> order = data.train;
  std::shuffle(order.begin(), order.end(), rng);
  std::vector<std::string> bank;
  for (int i = 0; i < std::min<int>(a.bank_size, static_cast<int>(order.size())); ++i)
    bank.push_back(data.samples[order[static_cast<std::size_t>(i)]].caption_long);

  // The TSM's text input. "retrieved" (default): what the pipeline gives it when it
  // plans, the bank caption nearest to the frame's E_I (top-1 cosine in D_T, as
  // Pipeline::plan retrieves it); "caption": the frame's own long caption, which the
  // pipeline never has at inference (DECISIONS.md "Planner").
  model::Mat text_emb;
  if (a.tsm_text == "retrieved") {
    model::TextBank tb(cc.embed_dim);
    tb.add_all(bank, embed_all_texts(*clip, tok, bank, a.max_tokens));
    text_emb = model::Mat(image_emb.rows(), cc.embed_dim);
    for (Eigen::Index i = 0; i < image_emb.rows(); ++i)
      text_emb.row(i) = tb.embedding(static_cast<std::size_t>(tb.top_k(image_emb.row(i), 1).at(0).index));
  } else {
    std::vector<std::string> longs;
    for (const auto& s : data.samples) longs.push_back(s.caption_long);
    text_emb = embed_all_texts(*clip, tok, longs, a.max_tokens);
  }
  model::Tsm tsm(pc.tsm);
  tsm.init(rng);
  metrics["tsm"] = train_tsm(tsm, tpn, image_emb, text_emb, data, a.mask, a.tsm, ctx);
  metrics["tsm"]["text"] = a.tsm_text;
  metrics["tsm"].erase("history");

  const double wall = now_seconds() - t_start;
  metrics["train_wall_seconds"] = wall;
  nlohmann::json card = {
      {"version", out.filename().string()},
      {"parent", a.init.empty() ? nlohmann::json(nullptr) : nlohmann::json(fs::path(a.init).filename().string())},
      {"datasets", dataset_cards},
      {"dataset_roles", "D_SC and D_TPN are these frames; D_TSM is built from the trained TPN's predictions"},
      {"seed", a.seed},
      {"preset", a.preset},
      {"command", command_line()},
      {"inputs", a.mask},
      {"metrics", metrics},
      {"created_at", iso_now()}};
  if (const char* extra = std::getenv("OLIVIA_TRAIN_CARD_COMMANDS")) card["commands"] = extra;
  model::ModelVersionFiles files{clip.get(), &tpn, &tsm, pc, merges, card, bank};
  const fs::path fresh = out.string() + ".new";
  fs::remove_all(fresh);
  model::write_model_version(fresh, files);
  // Swap in: the checkpoints stay beside the version unless asked to keep them inside.
  const fs::path old = out.string() + ".old";
  fs::remove_all(old);
  fs::rename(out, old);
  fs::rename(fresh, out);
  if (a.keep_checkpoints) fs::rename(old / "checkpoints", out / "checkpoints");
  fs::remove_all(old);
  std::cerr << "train: wrote " << out << " in " << static_cast<int>(wall) << " s\n";
  std::cout << card.dump(2) << "\n";
  return kExitOk;
}

constexpr const char* kFooter =
    "Stages (paper VI): sc_clip (Eq. 3 on D_SC), tpn (WTA on D_TPN), tsm (CE on k*, D_TSM built\n"
    "from the trained TPN). --stage tpn|tsm starts from --init's earlier stages; --warm-tpn\n"
    "also starts the TPN from --init's (a DAgger round continues training on aggregated data);\n"
    "--clearance-weight W adds the clearance loss (every mode away from LiDAR obstacles) to WTA;\n"
    "--tsm-text: the TSM learns from the bank caption retrieved for the frame, as at inference\n"
    "(default), or from the frame's own caption. Checkpoints per epoch in MODEL_DIR/checkpoints/\n"
    "with the AdamW moments (--resume continues where it stopped). --zero trains an ablation with\n"
    "that input zeroed (recorded in config.json and used at inference).";

void add_stage_options(CLI::App* sub, const std::string& flag, const std::string& stage, StageOptions& o) {
  sub->add_option("--epochs-" + flag, o.epochs, stage + " epochs")->check(CLI::Range(0, 1000000))->type_name("N");
  sub->add_option("--minutes-" + flag, o.minutes, "stop " + stage + " after the epoch that passes M minutes (0: no limit)")
      ->check(at_least(0))
      ->type_name("M");
}

void setup(CLI::App& root) {
  auto a = std::make_shared<TrainArgs>();
  CLI::App* sub =
      root.add_subcommand("train", "train OLiVia-Nav (SC-CLIP, TPN, TSM) and write a model version directory");
  sub->footer(kFooter);
  sub->add_option("--data", a->data, "data set directories (olivia sim generate), concatenated")
      ->required()
      ->type_name("DIR[,DIR...]")
      ->check(CLI::Validator(
          [](std::string& list) {
            std::stringstream ss(list);
            std::string dir;
            int n = 0;
            while (std::getline(ss, dir, ',')) {
              if (dir.empty()) continue;
              ++n;
              std::error_code ec;
              if (!fs::is_directory(dir, ec)) return "Directory does not exist: " + dir;
            }
            return n > 0 ? std::string{} : std::string("no directory given");
          },
          "", "DATA_DIRS"));
  sub->add_option("--out", a->out, "the model version directory to write")->required()->type_name("MODEL_DIR");
  sub->add_option("--preset", a->preset, "the model size (ignored with --init)")
      ->check(CLI::IsMember({"lite", "vitb16"}))
      ->type_name("NAME");
  sub->add_option("--stage", a->stage, "which stages to train")
      ->check(CLI::IsMember({"sc_clip", "tpn", "tsm", "all"}))
      ->type_name("STAGE");
  auto* init = sub->add_option("--init", a->init, "a finished model version to start from")
                   ->check(existing_dir())
                   ->type_name("MODEL_DIR");
  sub->add_option("--seed", a->seed, "seed of the initial weights and the shuffles")->type_name("N");
  sub->add_option("--epochs", a->sc.epochs, "epochs of every stage (then --epochs-<stage> override)")
      ->check(CLI::Range(0, 1000000))
      ->each([a](const std::string& v) { a->tpn.epochs = a->tsm.epochs = std::atoi(v.c_str()); })
      ->default_str("")
      ->type_name("N");
  add_stage_options(sub, "sc-clip", "SC-CLIP", a->sc);
  add_stage_options(sub, "tpn", "TPN", a->tpn);
  add_stage_options(sub, "tsm", "TSM", a->tsm);
  sub->add_option("--zero", a->zero, "train an ablation with this input zeroed (repeats)")
      ->check(CLI::IsMember({"image", "lidar", "text", "goal"}))
      ->allow_extra_args(false)
      ->default_str("")
      ->type_name("INPUT");
  sub->add_option("--threads", a->threads, "threads for the matrix products and the data loading")
      ->check(CLI::Range(1, 1024))
      ->type_name("T");
  sub->add_option("--max-samples", a->max_samples, "read at most N samples of each data set (0: all)")
      ->check(CLI::Range(0, 2000000000))
      ->type_name("N");
  sub->add_option("--bank-size", a->bank_size, "captions in the text bank D_T")
      ->check(CLI::Range(1, 100000000))
      ->type_name("N");
  sub->add_option("--max-tokens", a->max_tokens, "truncate captions to N tokens in training")
      ->check(CLI::Range(3, 1000000))
      ->type_name("N");
  sub->add_flag("--resume", a->resume, "continue from the checkpoints in MODEL_DIR/checkpoints/");
  sub->add_flag("--keep-checkpoints", a->keep_checkpoints, "keep the checkpoints inside the version");
  sub->add_flag("--warm-tpn", a->warm_tpn, "start the TPN from --init's (a DAgger round)")->needs(init);
  sub->add_option("--clearance-weight", a->tpn.clearance_weight, "weight of the TPN's clearance loss beside WTA")
      ->check(at_least(0))
      ->type_name("W");
  sub->add_option("--lr-tpn", a->tpn.lr, "the TPN's learning rate")->check(at_least(0))->type_name("LR");
  sub->add_option("--tsm-text", a->tsm_text, "the TSM's text input: the retrieved bank caption or the frame's own")
      ->check(CLI::IsMember({"retrieved", "caption"}))
      ->type_name("TEXT");
  on_run(sub, [a] { return run_train(*a); });
}

}  // namespace

OLIVIA_CLI_COMMAND("train", setup);

}  // namespace olivia::cli
