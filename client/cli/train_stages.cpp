#include "train_stages.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <iostream>
#include <numeric>

#include "olivia/model/error.hpp"
#include "olivia/model/finetune.hpp"
#include "olivia/model/losses.hpp"
#include "olivia/model/optim.hpp"
#include "olivia/model/safetensors.hpp"

namespace olivia::cli {

using model::Mat;
using model::ParamList;

std::vector<std::vector<std::int32_t>> token_rows(const model::Tokenizer& tok,
                                                  const std::vector<std::string>& texts, int context) {
  std::vector<std::vector<std::int32_t>> rows;
  rows.reserve(texts.size());
  for (const auto& t : texts) rows.push_back(tok.token_row(t, static_cast<std::size_t>(context)));
  return rows;
}

namespace {

// One optimiser step on one batch of sample indices at learning rate `lr`; returns the
// batch's loss.
using Update = std::function<double(const std::vector<int>& batch, model::AdamW& opt, float lr)>;

// The update of a stage whose step(batch) only accumulates gradients (TPN, TSM): grads
// zeroed, step, the global grad norm clipped to 1, AdamW.
Update gradient_update(const ParamList& params, std::function<double(const std::vector<int>&)> step) {
  return [params, step = std::move(step)](const std::vector<int>& idx, model::AdamW& opt, float lr) {
    model::zero_grads(params);
    const double loss = step(idx);
    model::clip_grad_norm(params, 1.0);
    opt.step(params, lr);
    return loss;
  };
}

// The epoch loop shared by the stages. update(batch, opt, lr) takes one optimiser step
// and returns the batch's loss; validate() returns the validation loss.
nlohmann::json run_stage(const std::string& name, const ParamList& params, std::vector<int> train,
                         const StageOptions& o, const StageContext& ctx, const Update& update,
                         const std::function<double()>& validate) {
  namespace fs = std::filesystem;
  fs::create_directories(ctx.checkpoints);
  const fs::path last = ctx.checkpoints / (name + ".safetensors");
  const fs::path best = ctx.checkpoints / (name + ".best.safetensors");
  const fs::path state = ctx.checkpoints / (name + ".json");
  nlohmann::json st = {{"epoch", -1}, {"best", nullptr}, {"done", false}, {"history", nlohmann::json::array()}};
  if (ctx.resume && fs::exists(state)) {
    std::ifstream(state) >> st;
    if (st.value("done", false)) {
      model::SafetensorsFile::load(best).read_all(params);
      std::cerr << name << ": resumed (already done)\n";
      return st;
    }
    if (fs::exists(last)) model::SafetensorsFile::load(last).read_all(params);
    std::cerr << name << ": resuming after epoch " << st["epoch"].get<int>() << "\n";
  }
  const fs::path moments = ctx.checkpoints / (name + ".adamw.safetensors");
  const int bs = std::max(1, o.batch);
  const int per_epoch = static_cast<int>((train.size() + bs - 1) / bs);
  model::AdamW opt({o.lr, 0.9f, 0.999f, 1e-8f, o.weight_decay});
  if (ctx.resume && st["epoch"].get<int>() >= 0 && fs::exists(moments)) opt.restore_state(moments, params);
  model::CosineSchedule sched;
  sched.base_lr = o.lr;
  sched.min_lr = o.lr * 0.05f;
  sched.total_steps = static_cast<int64_t>(per_epoch) * o.epochs;
  sched.warmup_steps = static_cast<int64_t>(o.warmup_fraction * static_cast<float>(sched.total_steps));
  model::EarlyStopping stop(o.patience);
  model::Rng rng(ctx.seed * 7919ULL + std::hash<std::string>{}(name) % 1000);
  const int first = st["epoch"].get<int>() + 1;
  for (const auto& h : st["history"]) stop.update(h.at("val").get<double>());
  for (int e = 0; e < first; ++e) std::shuffle(train.begin(), train.end(), rng);  // same order on resume
  int64_t gstep = static_cast<int64_t>(first) * per_epoch;
  const double t0 = now_seconds();
  for (int epoch = first; epoch < o.epochs; ++epoch) {
    std::shuffle(train.begin(), train.end(), rng);
    Progress bar(name + " epoch " + std::to_string(epoch + 1) + "/" + std::to_string(o.epochs),
                 static_cast<std::size_t>(per_epoch));
    double sum = 0;
    for (int b = 0; b < per_epoch; ++b) {
      const auto lo = static_cast<std::size_t>(b) * bs;
      const std::vector<int> idx(train.begin() + static_cast<std::ptrdiff_t>(lo),
                                 train.begin() + static_cast<std::ptrdiff_t>(std::min(train.size(), lo + bs)));
      const double loss = update(idx, opt, sched.lr(gstep++));
      if (!std::isfinite(loss)) throw model::ModelError(ErrorKind::kInternal, name + ": loss diverged");
      sum += loss;
      bar.update(static_cast<std::size_t>(b + 1), sum / (b + 1));
      if (o.minutes > 0 && (now_seconds() - t0) / 60.0 > o.minutes) {
        sum = sum / (b + 1) * per_epoch;  // mean over the batches done
        break;
      }
    }
    const double val = validate();
    const bool stop_now = stop.update(val);
    char tail[128];
    std::snprintf(tail, sizeof tail, "val %.4f%s", val, stop.improved() ? " (best)" : "");
    bar.finish(tail);
    st["history"].push_back({{"epoch", epoch}, {"train", sum / per_epoch}, {"val", val}});
    st["epoch"] = epoch;
    model::write_safetensors(last, params);
    opt.save_state(moments, params);
    if (stop.improved()) {
      model::write_safetensors(best, params);
      st["best"] = val;
      st["best_epoch"] = epoch;
    }
    std::ofstream(state) << st.dump(2);
    if (stop_now) break;
    if (o.minutes > 0 && (now_seconds() - t0) / 60.0 > o.minutes) {
      std::cerr << name << ": time budget reached after epoch " << epoch + 1 << "\n";
      break;
    }
  }
  if (fs::exists(best)) model::SafetensorsFile::load(best).read_all(params);
  st["done"] = true;
  std::ofstream(state) << st.dump(2);
  return st;
}

std::vector<float> gather_images(const TrainData& d, const std::vector<int>& idx) {
  std::vector<float> out;
  for (int i : idx) out.insert(out.end(), d.samples[i].image.begin(), d.samples[i].image.end());
  return out;
}

}  // namespace

// Stage 1: Eq. 3 with the fine-tuning module's step (model/finetune.hpp): the same loss
// settings, grad clipping and logit-scale clamp as the daemon's train job; the optimiser
// (lr, weight decay, cosine schedule) is this stage's, as it distils from scratch.
nlohmann::json train_sc_clip(model::ClipModel& clip, const model::Tokenizer& tok, const TrainData& d,
                             const StageOptions& o, const StageContext& ctx, int max_tokens) {
  const int context = std::min(max_tokens, clip.config().context_length);
  std::vector<std::string> longs, shorts;
  for (const auto& s : d.samples) {
    longs.push_back(s.caption_long);
    shorts.push_back(s.caption_short);
  }
  const auto tl = token_rows(tok, longs, context), ts = token_rows(tok, shorts, context);
  ParamList ps = clip.parameters();
  model::FineTuneSettings settings;
  settings.lr = o.lr;
  settings.weight_decay = o.weight_decay;
  auto pick = [](const std::vector<std::vector<std::int32_t>>& rows, const std::vector<int>& idx) {
    std::vector<std::vector<std::int32_t>> out;
    for (int i : idx) out.push_back(rows[i]);
    return out;
  };
  auto batch = [&](const std::vector<int>& idx) {
    model::CaptionedImages b;
    b.images = gather_images(d, idx);
    b.long_tokens = pick(tl, idx);
    b.short_tokens = pick(ts, idx);
    b.n = static_cast<int>(idx.size());
    return b;
  };
  auto update = [&](const std::vector<int>& idx, model::AdamW& opt, float lr) {
    return model::sc_clip_step(clip, opt, batch(idx), settings, lr);
  };
  auto validate = [&]() {
    double sum = 0;
    int n = 0;
    for (std::size_t lo = 0; lo < d.val.size(); lo += static_cast<std::size_t>(o.batch)) {
      const std::vector<int> idx(d.val.begin() + static_cast<std::ptrdiff_t>(lo),
                                 d.val.begin() + static_cast<std::ptrdiff_t>(std::min(d.val.size(), lo + o.batch)));
      if (idx.size() < 2) continue;
      const Mat img = clip.visual.encode(gather_images(d, idx), static_cast<int>(idx.size()));
      const auto r = model::sc_clip_loss(img, clip.text.encode(pick(tl, idx)), clip.text.encode(pick(ts, idx)),
                                         clip.logit_scale.value(0, 0), settings.sc_clip_loss());
      sum += r.loss;
      ++n;
    }
    return n ? sum / n : 0.0;
  };
  return run_stage("sc_clip", ps, d.train, o, ctx, update, validate);
}

Mat embed_all_images(const model::ClipModel& clip, const TrainData& d) {
  Mat out(static_cast<Eigen::Index>(d.samples.size()), clip.config().embed_dim);
  for (std::size_t lo = 0; lo < d.samples.size(); lo += 64) {
    std::vector<int> idx;
    for (std::size_t i = lo; i < std::min(d.samples.size(), lo + 64); ++i) idx.push_back(static_cast<int>(i));
    out.middleRows(static_cast<Eigen::Index>(lo), static_cast<Eigen::Index>(idx.size())) =
        clip.embed_images(gather_images(d, idx), static_cast<int>(idx.size()));
  }
  return out;
}

Mat embed_all_texts(const model::ClipModel& clip, const model::Tokenizer& tok,
                    const std::vector<std::string>& texts, int max_tokens) {
  const auto rows = token_rows(tok, texts, std::min(max_tokens, clip.config().context_length));
  Mat out(static_cast<Eigen::Index>(texts.size()), clip.config().embed_dim);
  for (std::size_t lo = 0; lo < rows.size(); lo += 64) {
    const std::size_t hi = std::min(rows.size(), lo + 64);
    std::vector<std::vector<std::int32_t>> part(rows.begin() + static_cast<std::ptrdiff_t>(lo),
                                                rows.begin() + static_cast<std::ptrdiff_t>(hi));
    out.middleRows(static_cast<Eigen::Index>(lo), static_cast<Eigen::Index>(hi - lo)) = clip.embed_texts(part);
  }
  return out;
}

namespace {
struct TpnBatch {
  Mat img, bev, goal, expert;
};
TpnBatch tpn_batch(const TrainData& d, const Mat& emb, const std::vector<int>& idx, const model::TpnConfig& c) {
  const auto b = static_cast<Eigen::Index>(idx.size());
  const Eigen::Index cells = static_cast<Eigen::Index>(c.bev_cells) * c.bev_cells;
  TpnBatch t{Mat(b, emb.cols()), Mat(b * cells, model::kBevFeatures), Mat(), Mat(b, 3 * c.poses())};
  std::vector<std::array<float, 3>> goals;
  for (Eigen::Index i = 0; i < b; ++i) {
    const auto& s = d.samples[idx[i]];
    t.img.row(i) = emb.row(idx[i]);
    t.bev.middleRows(i * cells, cells) = s.bev;
    goals.push_back(s.goal);
    for (int j = 0; j < 3 * c.poses(); ++j) t.expert(i, j) = s.expert[j];
  }
  t.goal = model::goal_features(goals);
  return t;
}
std::vector<int> all_of(const std::vector<int>& v) { return v; }
std::vector<const model::ObstaclePoints*> obstacles_of(const TrainData& d, const std::vector<int>& idx) {
  std::vector<const model::ObstaclePoints*> out;
  for (int i : idx) out.push_back(&d.samples[static_cast<std::size_t>(i)].obstacles);
  return out;
}
}  // namespace

nlohmann::json train_tpn(model::Tpn& tpn, const Mat& emb, const TrainData& d, const model::TpnInputMask& mask,
                         const StageOptions& o, const StageContext& ctx) {
  ParamList ps;
  tpn.parameters(ps);
  const auto& c = tpn.config();
  auto step = [&](const std::vector<int>& idx) {
    const TpnBatch b = tpn_batch(d, emb, idx, c);
    model::Tpn::Cache cache;
    const auto out = tpn.forward(b.img, b.bev, b.goal, static_cast<int>(idx.size()), mask, &cache);
    auto w = model::wta_loss(out.trajectories, b.expert);
    double loss = w.loss;
    if (o.clearance_weight > 0) {
      model::ClearanceConfig cc;
      cc.weight = o.clearance_weight;
      const auto cl = model::clearance_loss(out.trajectories, obstacles_of(d, idx), cc);
      for (std::size_t k = 0; k < w.dtraj.size(); ++k) w.dtraj[k] += cl.dtraj[k];
      loss += cl.loss;
    }
    tpn.backward(w.dtraj, cache);
    return loss;
  };
  double last_ade = 0, last_violations = 0;
  auto validate = [&]() {
    double sum = 0, ade = 0, violations = 0;
    for (std::size_t lo = 0; lo < d.val.size(); lo += 64) {
      const std::vector<int> idx(d.val.begin() + static_cast<std::ptrdiff_t>(lo),
                                 d.val.begin() + static_cast<std::ptrdiff_t>(std::min(d.val.size(), lo + 64)));
      const TpnBatch b = tpn_batch(d, emb, idx, c);
      const auto out = tpn.forward(b.img, b.bev, b.goal, static_cast<int>(idx.size()), mask, nullptr);
      const auto w = model::wta_loss(out.trajectories, b.expert);
      sum += w.loss * static_cast<double>(idx.size());
      violations += model::clearance_loss(out.trajectories, obstacles_of(d, idx)).violations;
      for (std::size_t i = 0; i < idx.size(); ++i)
        ade += model::mean_xy_distance(out.trajectories[w.winners[i]].row(static_cast<Eigen::Index>(i)).data(),
                                       b.expert.row(static_cast<Eigen::Index>(i)).data(), c.poses());
    }
    const double n = std::max<double>(1, static_cast<double>(d.val.size()));
    last_ade = ade / n;
    last_violations = violations / (n * c.k * (c.poses() - 1));
    return sum / n;
  };
  nlohmann::json st = run_stage("tpn", ps, all_of(d.train), o, ctx, gradient_update(ps, step), validate);
  validate();
  st["val_min_ade_m"] = last_ade;
  // Poses of all K modes within the clearance radius of a LiDAR obstacle point.
  st["val_clearance_violation_rate"] = last_violations;
  return st;
}

nlohmann::json train_tsm(model::Tsm& tsm, const model::Tpn& tpn, const Mat& emb, const Mat& text_emb,
                         TrainData& d, const model::InputMask& mask, const StageOptions& o,
                         const StageContext& ctx) {
  const auto& c = tpn.config();
  const int k = c.k, p = c.poses();
  // D_TSM: the TPN's K trajectories per sample and k*.
  std::vector<Mat> traj(static_cast<std::size_t>(k), Mat(static_cast<Eigen::Index>(d.samples.size()), 3 * p));
  for (std::size_t lo = 0; lo < d.samples.size(); lo += 64) {
    std::vector<int> idx;
    for (std::size_t i = lo; i < std::min(d.samples.size(), lo + 64); ++i) idx.push_back(static_cast<int>(i));
    const TpnBatch b = tpn_batch(d, emb, idx, c);
    const auto out = tpn.forward(b.img, b.bev, b.goal, static_cast<int>(idx.size()), mask.tpn(), nullptr);
    for (int j = 0; j < k; ++j)
      traj[j].middleRows(static_cast<Eigen::Index>(lo), static_cast<Eigen::Index>(idx.size())) = out.trajectories[j];
  }
  std::vector<int> hist(static_cast<std::size_t>(k), 0);
  for (std::size_t i = 0; i < d.samples.size(); ++i) {
    std::vector<const float*> rows;
    for (int j = 0; j < k; ++j) rows.push_back(traj[j].row(static_cast<Eigen::Index>(i)).data());
    d.samples[i].k_star = model::select_k_star(rows, d.samples[i].expert.data(), p, c.dt);
    ++hist[static_cast<std::size_t>(d.samples[i].k_star)];
  }
  ParamList ps;
  tsm.parameters(ps);
  auto batch = [&](const std::vector<int>& idx, Mat& te, std::vector<Mat>& tr, std::vector<int>& y) {
    const auto b = static_cast<Eigen::Index>(idx.size());
    te = Mat::Zero(b, text_emb.cols());
    tr.assign(static_cast<std::size_t>(k), Mat(b, 3 * p));
    y.clear();
    for (Eigen::Index i = 0; i < b; ++i) {
      if (!mask.zero_text) te.row(i) = text_emb.row(idx[i]);
      for (int j = 0; j < k; ++j) tr[j].row(i) = traj[j].row(idx[i]);
      y.push_back(d.samples[idx[i]].k_star);
    }
  };
  auto step = [&](const std::vector<int>& idx) {
    Mat te;
    std::vector<Mat> tr;
    std::vector<int> y;
    batch(idx, te, tr, y);
    model::Tsm::Cache cache;
    const Mat s = tsm.forward(te, tr, &cache);
    Mat ds;
    const double loss = model::cross_entropy_forward_backward(s, y, 0.0f, &ds);
    tsm.backward(ds, cache);
    return loss;
  };
  double acc = 0, sel_ade = 0;
  auto validate = [&]() {
    Mat te;
    std::vector<Mat> tr;
    std::vector<int> y;
    batch(d.val, te, tr, y);
    if (d.val.empty()) return 0.0;
    const Mat s = tsm.forward(te, tr, nullptr);
    const double loss = model::cross_entropy_forward_backward(s, y, 0.0f, nullptr);
    int ok = 0;
    double ade = 0;
    for (Eigen::Index i = 0; i < s.rows(); ++i) {
      Eigen::Index j = 0;
      s.row(i).maxCoeff(&j);
      ok += (j == y[static_cast<std::size_t>(i)]);
      ade += model::mean_xy_distance(tr[static_cast<std::size_t>(j)].row(i).data(),
                                     d.samples[d.val[static_cast<std::size_t>(i)]].expert.data(), p);
    }
    acc = static_cast<double>(ok) / static_cast<double>(s.rows());
    sel_ade = ade / static_cast<double>(s.rows());
    return loss;
  };
  nlohmann::json st = run_stage("tsm", ps, d.train, o, ctx, gradient_update(ps, step), validate);
  validate();
  st["val_accuracy"] = acc;
  st["val_selected_ade_m"] = sel_ade;
  st["k_star_histogram"] = hist;
  return st;
}

}  // namespace olivia::cli
