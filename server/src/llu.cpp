// The daemon's jobs: llu_update (paper IV-A.2, Eq. 4 on the buffer batch, a quality
// gate, a new immutable version, D_T rebuilt, hot swap), train (SC-CLIP re-distilled
// with Eq. 3 on every curated image, minibatched, gated on a held-out tenth of them,
// then the same version / D_T / swap path) and rebuild_bank.
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <fstream>
#include <numeric>
#include <random>

#include "olivia/model/losses.hpp"
#include "olivia/model/ops.hpp"
#include "olivia/model/optim.hpp"
#include "olivia/model/safetensors.hpp"
#include "olivia/server/app.hpp"
#include "olivia/server/log.hpp"

namespace olivia::server {

namespace fs = std::filesystem;
using model::Mat;

namespace {

struct PairSet {
  std::vector<float> images;  // (N, 3, R, R)
  std::vector<std::vector<std::int32_t>> tokens, short_tokens;  // T_l, T_s
  std::vector<std::int64_t> image_ids;
  int n = 0;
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
    s.images.insert(s.images.end(), chw.begin(), chw.end());
    texts.push_back(p.long_text);
    shorts.push_back(p.short_text.empty() ? p.long_text : p.short_text);
    s.image_ids.push_back(p.image_id);
    ++s.n;
  }
  s.tokens = m.tokenize(texts);
  s.short_tokens = m.tokenize(shorts);
  return s;
}

// Rows `idx` of a pair set (a minibatch).
PairSet subset(const PairSet& s, const std::vector<int>& idx) {
  PairSet out;
  const std::size_t per = s.n ? s.images.size() / static_cast<std::size_t>(s.n) : 0;
  for (int i : idx) {
    const auto at = s.images.begin() + static_cast<std::ptrdiff_t>(per * static_cast<std::size_t>(i));
    out.images.insert(out.images.end(), at, at + static_cast<std::ptrdiff_t>(per));
    out.tokens.push_back(s.tokens[static_cast<std::size_t>(i)]);
    out.short_tokens.push_back(s.short_tokens[static_cast<std::size_t>(i)]);
    out.image_ids.push_back(s.image_ids[static_cast<std::size_t>(i)]);
    ++out.n;
  }
  return out;
}

// AdamW without weight decay: a fine-tuning step must not pull the weights to zero.
model::AdamW fine_tuner(float lr) {
  model::AdamWConfig oc;
  oc.lr = lr;
  oc.weight_decay = 0.0f;
  return model::AdamW(oc);
}

struct Retrieval {
  double top1 = 0;  // image -> text, among the set's own captions
  double loss = 0;  // Eq. 4, mean
};

Retrieval evaluate(const model::ClipModel& clip, const PairSet& s) {
  Retrieval r;
  if (s.n == 0) return r;
  const Mat img = clip.visual.encode(s.images, s.n);
  const Mat txt = clip.text.encode(s.tokens);
  r.loss = model::sit_loss(img, txt, clip.logit_scale.value(0, 0), true).loss;
  const Mat sims = model::l2_normalize_forward(img) * model::l2_normalize_forward(txt).transpose();
  int hits = 0;
  for (int i = 0; i < s.n; ++i) {
    Eigen::Index best;
    sims.row(i).maxCoeff(&best);
    hits += best == i;
  }
  r.top1 = static_cast<double>(hits) / s.n;
  return r;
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
    if (!out) throw Error(ErrorKind::kIo, "cannot write card.json");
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
  // beside the others (temporary directory, fsync, rename), registered, D_T rebuilt with
  // the new F_T, then the swap; the images trained on are marked trained.
  auto commit = [this](JobContext& ctx, const std::shared_ptr<const ServingModel>& parent, model::ClipModel& clip_ref,
                       nlohmann::json& metrics, const std::vector<std::int64_t>& image_ids,
                       const std::string& kind) -> std::string {
    auto* clip = &clip_ref;
    const std::string version = db_->read([](store::Connection& c) { return store::next_model_version(c); });
    nlohmann::json card = parent->card.is_object() ? parent->card : nlohmann::json::object();
    card["version"] = version;
    card["parent"] = parent->version;
    card["created_by"] = kind + " job " + std::to_string(ctx.job().id);
    card["metrics"] = metrics;
    card["trained_images"] = image_ids;
    card["created_at"] = std::to_string(static_cast<long long>(unix_now()));
    const fs::path dir = write_version(*this, *parent, *clip, version, card);
    db_->write([&](store::Connection& c) {
      store::ModelRecord rec;
      rec.version = version;
      rec.dir = fs::relative(dir, config_.data_dir).string();
      rec.parent = parent->version;
      rec.card = card;
      store::insert_model(c, rec);
    });
    ctx.check();

    // D_T rebuilt with the new F_T, then the swap; the batch is marked trained.
    auto next = load_serving_model(dir, version);
    {
      std::lock_guard lock(bank_mu_);
      next = next->with_bank(bank_for(*next, true));
      db_->write([&](store::Connection& c) {
        store::set_active_model(c, version);
        store::audit(c, "job:" + std::to_string(ctx.job().id), "model.activate", "model:" + version,
                     {{"previous", parent->version}, {"reason", kind}});
        for (auto id : image_ids) store::set_image_status(c, id, "trained");
      });
      publish(next);
    }
    metrics["model_version"] = version;
    metrics["bank_size"] = next->bank->size();
    log_info(kind + " activated a new version", {{"version", version}, {"parent", parent->version}});
    return version;
  };

  jobs_->add_handler("llu_update", [this, commit](JobContext& ctx) {
    const auto parent = serving();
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
    clip->logit_scale.requires_grad = false;           // mu is frozen (Eq. 4)
    const PairSet batch = load_pairs(*this, *parent, batch_pairs);
    const PairSet probe = load_pairs(*this, *parent, probe_pairs);
    if (batch.n < 2) throw Error(ErrorKind::kConflict, "llu_update: fewer than 2 batch images are readable");
    const Retrieval before_batch = evaluate(*clip, batch), before_probe = evaluate(*clip, probe);
    ctx.step(0.05, 0);

    const int steps = params.value("steps", config_.llu_steps);
    const float lr = static_cast<float>(params.value("lr", config_.llu_lr));
    model::AdamW opt = fine_tuner(lr);
    model::ParamList ps = clip->parameters();
    const float logit_scale = clip->logit_scale.value(0, 0);
    double loss = 0;
    for (int step = 1; step <= steps; ++step) {
      model::zero_grads(ps);
      model::ImageEncoder::Cache ic;
      model::TextEncoder::Cache tc;
      const Mat img = clip->visual.forward(batch.images, batch.n, &ic);
      const Mat txt = clip->text.forward(batch.tokens, &tc);
      auto r = model::sit_loss(img, txt, logit_scale, true);  // Eq. 4
      clip->visual.backward(r.d_image, ic);
      clip->text.backward(r.d_text, tc);
      model::clip_grad_norm(ps, 1.0);
      opt.step(ps);
      loss = r.loss;
      ctx.step(0.05 + 0.75 * step / steps, step, loss);
    }
    const Retrieval after_batch = evaluate(*clip, batch), after_probe = evaluate(*clip, probe);
    const double probe_drop = before_probe.top1 - after_probe.top1;
    const bool batch_ok = after_batch.loss < before_batch.loss && after_batch.top1 >= before_batch.top1;
    const bool probe_ok = probe.n == 0 || probe_drop <= config_.llu_probe_drop;
    nlohmann::json metrics = {
        {"parent", parent->version},
        {"batch", {{"images", batch.n}, {"top1_before", before_batch.top1}, {"top1_after", after_batch.top1},
                   {"loss_before", before_batch.loss}, {"loss_after", after_batch.loss}}},
        {"probe", {{"images", probe.n}, {"top1_before", before_probe.top1}, {"top1_after", after_probe.top1},
                   {"max_drop", config_.llu_probe_drop}}},
        {"steps", steps},
        {"lr", lr},
        {"gate_passed", batch_ok && probe_ok}};
    if (!(batch_ok && probe_ok)) {
      throw Error(ErrorKind::kConflict, std::string("quality gate rejected the update: ") +
                                            (batch_ok ? "probe retrieval dropped by " + std::to_string(probe_drop)
                                                      : "batch retrieval did not improve") +
                                            "; metrics " + metrics.dump());
    }
    ctx.step(0.82, steps, loss);

    commit(ctx, parent, *clip, metrics, batch.image_ids, "llu_update");
    return metrics;
  });

  // train: SC-CLIP re-distilled with Eq. 3 (long and short captions, paper VI stage 1)
  // on every image that has an accepted caption, in shuffled minibatches for `epochs`
  // passes. A seeded tenth of the images (at least 2) is held out; the gate wants the
  // held-out Eq. 4 loss lower and its top-1 retrieval not worse than --llu-probe-drop.
  jobs_->add_handler("train", [this, commit](JobContext& ctx) {
    const auto parent = serving();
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
    if (train.n < 2 || probe.n < 2) throw Error(ErrorKind::kConflict, "train: too few readable images");
    const Retrieval before = evaluate(*clip, probe);
    ctx.step(0.05, 0);

    const int epochs = params.value("epochs", 2);
    const int bs = std::max(2, params.value("batch", 32));
    const float lr = static_cast<float>(params.value("lr", config_.llu_lr));
    model::AdamW opt = fine_tuner(lr);
    model::ParamList ps = clip->parameters();
    model::ScClipLossConfig lc;
    lc.label_smoothing = 0.1f;
    lc.pca_components = std::min(lc.pca_components, bs - 1);
    std::vector<int> order(static_cast<std::size_t>(train.n));
    std::iota(order.begin(), order.end(), 0);
    const int per_epoch = (train.n + bs - 1) / bs;
    const std::int64_t total = static_cast<std::int64_t>(per_epoch) * epochs;
    std::int64_t step = 0;
    double loss = 0;
    for (int e = 0; e < epochs; ++e) {
      std::shuffle(order.begin(), order.end(), rng);
      for (int b = 0; b < per_epoch; ++b) {
        const auto lo = static_cast<std::size_t>(b) * static_cast<std::size_t>(bs);
        std::vector<int> idx(order.begin() + static_cast<std::ptrdiff_t>(lo),
                             order.begin() + static_cast<std::ptrdiff_t>(std::min(order.size(), lo + bs)));
        if (idx.size() < 2) continue;
        const PairSet mb = subset(train, idx);
        model::zero_grads(ps);
        model::ImageEncoder::Cache ic;
        model::TextEncoder::Cache tl, ts;
        const Mat img = clip->visual.forward(mb.images, mb.n, &ic);
        const Mat el = clip->text.forward(mb.tokens, &tl);
        const Mat es = clip->text.forward(mb.short_tokens, &ts);
        const auto r = model::sc_clip_loss(img, el, es, clip->logit_scale.value(0, 0), lc);  // Eq. 3
        clip->visual.backward(r.d_image, ic);
        clip->text.backward(r.d_text_long, tl);
        clip->text.backward(r.d_text_short, ts);
        clip->logit_scale.grad(0, 0) += static_cast<float>(r.d_logit_scale);
        model::clip_grad_norm(ps, 1.0);
        opt.step(ps);
        clip->logit_scale.value(0, 0) = std::min(clip->logit_scale.value(0, 0), std::log(100.0f));
        loss = r.loss;
        ++step;
        ctx.step(0.05 + 0.75 * static_cast<double>(step) / static_cast<double>(total), step, loss);
      }
    }
    const Retrieval after = evaluate(*clip, probe);
    const bool ok = after.loss < before.loss && before.top1 - after.top1 <= config_.llu_probe_drop;
    nlohmann::json metrics = {
        {"parent", parent->version},
        {"train", {{"images", train.n}, {"epochs", epochs}, {"batch", bs}, {"steps", step}, {"loss_last", loss}}},
        {"held_out", {{"images", probe.n}, {"top1_before", before.top1}, {"top1_after", after.top1},
                      {"loss_before", before.loss}, {"loss_after", after.loss}, {"max_drop", config_.llu_probe_drop}}},
        {"lr", lr},
        {"gate_passed", ok}};
    if (!ok) {
      throw Error(ErrorKind::kConflict, "quality gate rejected the training: held-out retrieval did not improve; "
                                        "metrics " + metrics.dump());
    }
    ctx.step(0.82, step, loss);
    commit(ctx, parent, *clip, metrics, train.image_ids, "train");
    return metrics;
  });
}

}  // namespace olivia::server
