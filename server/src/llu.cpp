// The daemon's jobs: llu_update (paper IV-A.2, Eq. 4 on the buffer batch, a quality
// gate, a new immutable version, D_T rebuilt, hot swap), train (SC-CLIP re-distilled
// with Eq. 3 on every curated image, minibatched, gated on a held-out tenth of them,
// then the same version / D_T / swap path) and rebuild_bank. The Eq. 3 and Eq. 4 steps,
// the retrieval evaluation and the LLU gate are model/finetune.hpp's, shared with
// `olivia train` and `olivia eval --table2`. A swap never undoes an activation made while
// the job ran (commit below).
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <fstream>
#include <numeric>
#include <optional>
#include <random>

#include "olivia/model/finetune.hpp"
#include "olivia/model/safetensors.hpp"
#include "olivia/server/app.hpp"
#include "olivia/server/log.hpp"
#include "olivia/store/storage.hpp"

namespace olivia::server {

namespace fs = std::filesystem;

namespace {

// Image-caption pairs of the store, ready for the encoders, with their image ids.
struct PairSet {
  model::CaptionedImages pairs;        // images (N, 3, R, R), T_l, T_s
  std::vector<std::int64_t> image_ids;  // N
  int n() const { return pairs.n; }
};

PairSet load_pairs(const App& app, const ServingModel& m, const std::vector<store::TrainingPair>& pairs) {
  PairSet s;
  std::vector<std::string> texts, shorts;
  for (const auto& p : pairs) {
    std::string bytes;
    try {
      bytes = app.blobs().get(p.sha256);
    } catch (const std::exception&) {
      continue;  // a deleted blob: skip the pair
    }
    auto chw = model::preprocess_image(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size(), m.preprocess);
    s.pairs.images.insert(s.pairs.images.end(), chw.begin(), chw.end());
    texts.push_back(p.long_text);
    shorts.push_back(p.short_text.empty() ? p.long_text : p.short_text);
    s.image_ids.push_back(p.image_id);
    ++s.pairs.n;
  }
  s.pairs.long_tokens = m.tokenize(texts);
  s.pairs.short_tokens = m.tokenize(shorts);
  return s;
}

// The fine-tuning settings of a job: the shared defaults (model/finetune.hpp), with the
// daemon's --llu-lr, --llu-steps and --llu-probe-drop, and a job's own "lr" / "steps".
model::FineTuneSettings job_settings(const ServerConfig& config, const nlohmann::json& params) {
  model::FineTuneSettings s;
  s.lr = static_cast<float>(params.value("lr", config.llu_lr));
  s.llu_steps = params.value("steps", config.llu_steps);
  s.max_probe_drop = config.llu_probe_drop;
  return s;
}

// The newest audit row at the start of a fine-tuning job. Every activation (an
// operator's, a rollback, a job's own) writes a "model.activate" row in the transaction
// that changes the active version, under the swap lock; rows after this one are
// activations that happened while the job ran.
std::int64_t last_audit_id(store::Connection& c) {
  auto st = c.prepare("SELECT COALESCE(MAX(id), 0) FROM audit_log");
  return st.step() ? st.col_int(0) : 0;
}

// The last model activation logged after audit row `since`, if any.
std::optional<store::AuditEntry> activation_since(store::Connection& c, std::int64_t since) {
  std::optional<store::AuditEntry> last;
  store::Page page;
  page.cursor = since;
  for (;;) {
    const auto rows = store::list_audit(c, page);
    for (const auto& e : rows)
      if (e.action == "model.activate") last = e;
    if (static_cast<int>(rows.size()) < page.limit) return last;
    page.cursor = rows.back().id;
  }
}

void fsync_file(const fs::path& p) {
  int fd = ::open(p.c_str(), O_RDONLY);
  if (fd < 0) throw Error(ErrorKind::kIo, "cannot open " + p.string());
  const int rc = ::fsync(fd);
  ::close(fd);
  if (rc != 0) throw Error(ErrorKind::kIo, "cannot fsync " + p.string());
}

// Writes the new version into models/.tmp-<version>-<pid>, fsyncs, renames it into place.
// A daemon killed during an earlier write of this version left its temporary directory,
// or, killed between the rename and the store's INSERT, the version's directory itself:
// the store does not list the version, so nothing refers to either and both are removed
// (otherwise every later update would stop on "exists").
fs::path write_version(App& app, const ServingModel& parent, model::ClipModel& clip, const std::string& version,
                       const nlohmann::json& card) {
  const fs::path root = app.models_dir();
  fs::create_directories(root);
  const fs::path tmp = root / (".tmp-" + version + "-" + std::to_string(::getpid()));
  const fs::path final_dir = root / version;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(root)) {
    if (e.path().filename().string().rfind(".tmp-" + version + "-", 0) == 0) fs::remove_all(e.path(), ec);
  }
  if (fs::exists(final_dir)) {
    if (app.db().read([&](store::Connection& c) { return store::get_model(c, version).has_value(); })) {
      throw Error(ErrorKind::kConflict, "model directory " + final_dir.string() + " exists");
    }
    log_warn("removing an unregistered model directory left by an interrupted update",
             {{"dir", final_dir.string()}});
    fs::remove_all(final_dir);
  }
  fs::create_directories(tmp);
  // Every file of the parent but the weights and the card (config, merges, bank seeds, ...).
  for (const auto& e : fs::directory_iterator(parent.dir)) {
    const auto name = e.path().filename().string();
    if (!e.is_regular_file() || name == "model.safetensors" || name == "card.json") continue;
    fs::copy_file(e.path(), tmp / name);
  }
  // Weights: the fine-tuned CLIP tensors plus the parent's others (tpn.*, tsm.*), unchanged.
  model::ParamList params = clip.parameters();
  const auto parent_file = model::SafetensorsFile::load(parent.dir / "model.safetensors");
  std::vector<std::unique_ptr<model::Param>> extras;
  for (const auto& name : parent_file.names()) {
    if (model::find_param(params, name)) continue;
    auto p = std::make_unique<model::Param>();
    parent_file.read_into(name, *p);
    params.push_back({name, p.get()});
    extras.push_back(std::move(p));
  }
  model::write_safetensors(tmp / "model.safetensors", params, {{"format", "pt"}});
  {
    std::ofstream out(tmp / "card.json");
    out << card.dump(2) << "\n";
    out.flush();
    if (!out) store::throw_write_error("cannot write " + (tmp / "card.json").string(), errno);
  }
  for (const auto& e : fs::directory_iterator(tmp)) fsync_file(e.path());
  store::fsync_directory(tmp);
  fs::rename(tmp, final_dir);
  store::fsync_directory(root);
  return final_dir;
}

}  // namespace

void App::register_job_handlers() {
  jobs_->add_handler("rebuild_bank", [this](JobContext& ctx) {
    auto m = serving();
    ctx.step(0.1, 0);
    std::lock_guard lock(bank_mu_);
    auto current = model_.get();
    if (!current || current->version != m->version) m = current;  // swapped meanwhile: rebuild the new one
    auto bank = bank_for(*m, true);
    publish(m->with_bank(bank));
    ctx.step(1.0, 1);
    return nlohmann::json{{"model_version", m->version}, {"bank_size", bank->size()}};
  });

  // The end of a fine-tuning job whose gate passed: a new immutable version written
  // beside the others (temporary directory, fsync, rename) and registered; then, unless
  // the active version was changed while the job ran, D_T rebuilt with the new F_T and
  // the swap, and the images trained on are marked trained. An activation during the
  // job (an operator's rollback, say) wins: the child is registered, not activated, its
  // images stay captioned, and the result says why ("activated": false, "reason").
  // `audit_mark` is last_audit_id() at the job's start.
  auto commit = [this](JobContext& ctx, const std::shared_ptr<const ServingModel>& parent, model::ClipModel& clip,
                       nlohmann::json& metrics, const std::vector<std::int64_t>& image_ids, const std::string& kind,
                       std::int64_t audit_mark) -> std::string {
    const std::string version = db_->read([](store::Connection& c) { return store::next_model_version(c); });
    nlohmann::json card = parent->card.is_object() ? parent->card : nlohmann::json::object();
    card["version"] = version;
    card["parent"] = parent->version;
    card["created_by"] = kind + " job " + std::to_string(ctx.job().id);
    card["metrics"] = metrics;
    card["trained_images"] = image_ids;
    card["created_at"] = std::to_string(static_cast<long long>(unix_now()));
    const fs::path dir = write_version(*this, *parent, clip, version, card);
    db_->write([&](store::Connection& c) {
      store::ModelRecord rec;
      rec.version = version;
      rec.dir = fs::relative(dir, config_.data_dir).string();
      rec.parent = parent->version;
      rec.card = card;
      store::insert_model(c, rec);
    });
    metrics["model_version"] = version;
    ctx.check();

    // D_T rebuilt with the new F_T, then the swap; the batch is marked trained. The
    // check and the swap run under the swap lock, as activate_version does.
    auto next = load_serving_model(dir, version);
    {
      std::lock_guard lock(bank_mu_);
      const auto current = model_.get();
      const auto activation = db_->read([&](store::Connection& c) { return activation_since(c, audit_mark); });
      if (activation || !current || current->version != parent->version) {
        const std::string now = current ? current->version : std::string("none");
        const std::string reason =
            now != parent->version
                ? "the active version changed from " + parent->version + " to " + now + " while the job ran"
                : parent->version + " was activated again while the job ran";
        metrics["activated"] = false;
        metrics["reason"] = reason + (activation ? " (by " + activation->actor + ")" : std::string()) +
                            "; " + version + " is registered, not activated";
        metrics["active_version"] = now;
        log_warn(kind + " registered a new version without activating it",
                 {{"version", version}, {"parent", parent->version}, {"active", now}, {"reason", reason}});
        return version;
      }
      next = next->with_bank(bank_for(*next, true));
      db_->write([&](store::Connection& c) {
        store::set_active_model(c, version);
        store::audit(c, "job:" + std::to_string(ctx.job().id), "model.activate", "model:" + version,
                     {{"previous", parent->version}, {"reason", kind}});
        for (auto id : image_ids) store::set_image_status(c, id, "trained");
      });
      publish(next);
    }
    metrics["activated"] = true;
    metrics["bank_size"] = next->bank->size();
    log_info(kind + " activated a new version", {{"version", version}, {"parent", parent->version}});
    return version;
  };

  // The version a fine-tuning job starts from and the audit mark commit() compares
  // with, read together under the swap lock (no activation can fall between them).
  auto start = [this](std::shared_ptr<const ServingModel>& parent, std::int64_t& audit_mark) {
    std::lock_guard lock(bank_mu_);
    parent = serving();
    audit_mark = db_->read([](store::Connection& c) { return last_audit_id(c); });
  };

  jobs_->add_handler("llu_update", [this, commit, start](JobContext& ctx) {
    std::shared_ptr<const ServingModel> parent;
    std::int64_t audit_mark = 0;
    start(parent, audit_mark);
    const auto& params = ctx.job().params;
    std::vector<store::TrainingPair> batch_pairs;
    std::vector<store::TrainingPair> probe_pairs;
    db_->read([&](store::Connection& c) {
      if (params.contains("image_ids") && params["image_ids"].is_array()) {
        std::vector<std::int64_t> ids;
        for (const auto& v : params["image_ids"]) {
          if (v.is_number_integer()) ids.push_back(v.get<std::int64_t>());
        }
        batch_pairs = store::training_pairs_for(c, ids);
      } else {
        batch_pairs = store::captioned_batch(c, config_.llu_batch);
      }
      // The held-out probe set: images trained on by earlier updates (what the model
      // should not forget), up to 64, picked by a seeded shuffle.
      auto st = c.prepare(
          "SELECT i.id, c.id, i.sha256, c.long_text, c.short_text FROM images i JOIN captions c ON c.id = "
          "(SELECT MAX(id) FROM captions WHERE image_id = i.id AND status = 'accepted') WHERE i.status = 'trained'");
      while (st.step()) probe_pairs.push_back({st.col_int(0), st.col_int(1), st.col_text(2), st.col_text(3), st.col_text(4)});
    });
    std::mt19937_64 rng(static_cast<std::uint64_t>(ctx.job().id));
    std::shuffle(probe_pairs.begin(), probe_pairs.end(), rng);
    if (probe_pairs.size() > 64) probe_pairs.resize(64);
    if (batch_pairs.size() < 2) throw Error(ErrorKind::kConflict, "llu_update needs at least 2 captioned images");
    ctx.step(0.02, 0);

    auto clip = model::ClipModel::load(parent->dir);  // a private, trainable copy of F_I and F_T
    const PairSet batch = load_pairs(*this, *parent, batch_pairs);
    const PairSet probe = load_pairs(*this, *parent, probe_pairs);
    if (batch.n() < 2) throw Error(ErrorKind::kConflict, "llu_update: fewer than 2 batch images are readable");
    const model::RetrievalScore before_batch = model::evaluate_retrieval(*clip, batch.pairs);
    const model::RetrievalScore before_probe = model::evaluate_retrieval(*clip, probe.pairs);
    ctx.step(0.05, 0);

    // Eq. 4, the same update `olivia eval --table2` measures (model/finetune.hpp).
    const model::FineTuneSettings settings = job_settings(config_, params);
    const int steps = settings.llu_steps;
    double loss = 0;
    model::llu_update(*clip, batch.pairs, settings, [&](int step, double step_loss) {
      loss = step_loss;
      ctx.step(0.05 + 0.75 * step / steps, step, loss);
    });
    const model::RetrievalScore after_batch = model::evaluate_retrieval(*clip, batch.pairs);
    const model::RetrievalScore after_probe = model::evaluate_retrieval(*clip, probe.pairs);
    const model::LluGate gate =
        model::llu_gate(before_batch, after_batch, before_probe, after_probe, probe.n(), settings);
    nlohmann::json metrics = {
        {"parent", parent->version},
        {"batch", {{"images", batch.n()}, {"top1_before", before_batch.top1}, {"top1_after", after_batch.top1},
                   {"loss_before", before_batch.loss}, {"loss_after", after_batch.loss}}},
        {"probe", {{"images", probe.n()}, {"top1_before", before_probe.top1}, {"top1_after", after_probe.top1},
                   {"max_drop", settings.max_probe_drop}}},
        {"steps", steps},
        {"lr", settings.lr},
        {"gate_passed", gate.passed()}};
    if (!gate.passed()) {
      throw Error(ErrorKind::kConflict,
                  "quality gate rejected the update: " + gate.reason() + "; metrics " + metrics.dump());
    }
    ctx.step(0.82, steps, loss);

    commit(ctx, parent, *clip, metrics, batch.image_ids, "llu_update", audit_mark);
    return metrics;
  });

  // train: SC-CLIP re-distilled with Eq. 3 (long and short captions, paper VI stage 1)
  // on every image that has an accepted caption, in shuffled minibatches for `epochs`
  // passes. A seeded tenth of the images (at least 2) is held out; the gate wants the
  // held-out Eq. 4 loss lower and its top-1 retrieval not worse than --llu-probe-drop.
  jobs_->add_handler("train", [this, commit, start](JobContext& ctx) {
    std::shared_ptr<const ServingModel> parent;
    std::int64_t audit_mark = 0;
    start(parent, audit_mark);
    const auto& params = ctx.job().params;
    std::vector<store::TrainingPair> pairs;
    db_->read([&](store::Connection& c) {
      auto st = c.prepare(
          "SELECT i.id, c.id, i.sha256, c.long_text, c.short_text FROM images i JOIN captions c ON c.id = "
          "(SELECT MAX(id) FROM captions WHERE image_id = i.id AND status = 'accepted') "
          "WHERE i.status IN ('captioned', 'trained') ORDER BY i.id");
      while (st.step()) pairs.push_back({st.col_int(0), st.col_int(1), st.col_text(2), st.col_text(3), st.col_text(4)});
    });
    const int max_images = params.value("max_images", 4096);
    std::mt19937_64 rng(static_cast<std::uint64_t>(params.value("seed", ctx.job().id)));
    std::shuffle(pairs.begin(), pairs.end(), rng);
    if (static_cast<int>(pairs.size()) > max_images) pairs.resize(static_cast<std::size_t>(max_images));
    if (pairs.size() < 6) throw Error(ErrorKind::kConflict, "train needs at least 6 images with accepted captions");
    const std::size_t held = std::max<std::size_t>(2, pairs.size() / 10);
    const std::vector<store::TrainingPair> held_pairs(pairs.begin(), pairs.begin() + static_cast<std::ptrdiff_t>(held));
    const std::vector<store::TrainingPair> train_pairs(pairs.begin() + static_cast<std::ptrdiff_t>(held), pairs.end());
    ctx.step(0.02, 0);
    auto clip = model::ClipModel::load(parent->dir);
    const PairSet train = load_pairs(*this, *parent, train_pairs);
    const PairSet probe = load_pairs(*this, *parent, held_pairs);
    if (train.n() < 2 || probe.n() < 2) throw Error(ErrorKind::kConflict, "train: too few readable images");
    const model::RetrievalScore before = model::evaluate_retrieval(*clip, probe.pairs);
    ctx.step(0.05, 0);

    // Eq. 3 in shuffled minibatches, with the daemon's fine-tuning settings (model/finetune.hpp).
    const int epochs = params.value("epochs", 2);
    const int bs = std::max(2, params.value("batch", 32));
    const model::FineTuneSettings settings = job_settings(config_, params);
    model::AdamW opt(settings.adamw());
    std::vector<int> order(static_cast<std::size_t>(train.n()));
    std::iota(order.begin(), order.end(), 0);
    const int per_epoch = (train.n() + bs - 1) / bs;
    const std::int64_t total = static_cast<std::int64_t>(per_epoch) * epochs;
    std::int64_t step = 0;
    double loss = 0;
    for (int e = 0; e < epochs; ++e) {
      std::shuffle(order.begin(), order.end(), rng);
      model::sc_clip_epoch(*clip, opt, train.pairs, order, bs, settings, [&](double step_loss) {
        loss = step_loss;
        ++step;
        ctx.step(0.05 + 0.75 * static_cast<double>(step) / static_cast<double>(total), step, loss);
      });
    }
    const model::RetrievalScore after = model::evaluate_retrieval(*clip, probe.pairs);
    const bool ok = after.loss < before.loss && before.top1 - after.top1 <= settings.max_probe_drop;
    nlohmann::json metrics = {
        {"parent", parent->version},
        {"train", {{"images", train.n()}, {"epochs", epochs}, {"batch", bs}, {"steps", step}, {"loss_last", loss}}},
        {"held_out", {{"images", probe.n()}, {"top1_before", before.top1}, {"top1_after", after.top1},
                      {"loss_before", before.loss}, {"loss_after", after.loss}, {"max_drop", settings.max_probe_drop}}},
        {"lr", settings.lr},
        {"gate_passed", ok}};
    if (!ok) {
      throw Error(ErrorKind::kConflict, "quality gate rejected the training: held-out retrieval did not improve; "
                                        "metrics " + metrics.dump());
    }
    ctx.step(0.82, step, loss);
    commit(ctx, parent, *clip, metrics, train.image_ids, "train", audit_mark);
    return metrics;
  });
}

}  // namespace olivia::server
