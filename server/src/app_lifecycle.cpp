// The lifelong-learning loop around the served model: D_T (build, grow, rebuild),
// activation (hot swap, rollback) and the automatic llu_update trigger.
#include <algorithm>
#include <set>

#include "olivia/model/pipeline.hpp"
#include "olivia/server/app.hpp"
#include "olivia/server/log.hpp"

namespace olivia::server {

namespace fs = std::filesystem;
using model::Mat;

namespace {

// D_T from stored rows (their ids as row metadata); null when a row's width is not `dim`.
std::shared_ptr<const model::TextBank> bank_from(const std::vector<store::BankEntry>& rows, int dim) {
  std::vector<std::string> texts;
  std::vector<model::BankRowMeta> metas;
  Mat m(static_cast<Eigen::Index>(rows.size()), dim);
  for (std::size_t i = 0; i < rows.size(); ++i) {
    if (static_cast<int>(rows[i].embedding.size()) != dim) return nullptr;
    texts.push_back(rows[i].text);
    metas.push_back({rows[i].id, rows[i].caption_id});
    m.row(static_cast<Eigen::Index>(i)) = Eigen::Map<const model::RowVec>(rows[i].embedding.data(), dim);
  }
  auto b = std::make_shared<model::TextBank>(dim);
  b->add_all(texts, m, metas);
  return b;
}

std::vector<float> row_vector(const Mat& m, Eigen::Index r) {
  std::vector<float> v(static_cast<std::size_t>(m.cols()));
  for (Eigen::Index c = 0; c < m.cols(); ++c) v[static_cast<std::size_t>(c)] = m(r, c);
  return v;
}

}  // namespace

std::shared_ptr<const model::TextBank> App::bank_for(const ServingModel& m, bool rebuild) {
  if (!rebuild) {
    auto rows = db_->read([&](store::Reader& c) { return store::load_bank(c, m.version); });
    if (!rows.empty()) {
      if (auto b = bank_from(rows, m.embed_dim())) return b;
      log_warn("stored text bank does not match the model's width; rebuilding", {{"version", m.version}});
    }
  }
  // Seeds: those already chosen for an earlier bank (so D_T keeps its subset across
  // versions), else a randomised subset of --bank-seed or the version's bank.jsonl.
  std::vector<std::string> seeds = db_->read([](store::Reader& r) { return store::latest_bank_seeds(r); });
  if (seeds.empty()) {
    std::vector<std::string> all =
        !config_.bank_seed.empty() ? read_seed_captions(config_.bank_seed) : m.pipeline->bank().captions();
    seeds = random_subset(std::move(all), static_cast<std::size_t>(config_.bank_size), 20240917);
  }
  auto accepted = db_->read([](store::Reader& c) { return store::accepted_captions(c); });
  std::vector<std::string> texts = seeds;
  for (const auto& a : accepted) texts.push_back(a.long_text);
  const Mat emb = m.pipeline->embed_texts(texts);
  std::vector<store::BankEntry> rows;
  rows.reserve(texts.size());
  for (std::size_t i = 0; i < texts.size(); ++i) {
    store::BankEntry e;
    if (i >= seeds.size()) e.caption_id = accepted[i - seeds.size()].id;
    e.text = texts[i];
    e.embedding = row_vector(emb, static_cast<Eigen::Index>(i));
    rows.push_back(std::move(e));
  }
  auto stored = db_->write([&](store::Writer& c) {
    store::replace_bank(c, m.version, rows);
    return store::load_bank(c, m.version);
  });
  log_info("text bank built", {{"version", m.version}, {"seed", seeds.size()}, {"accepted", accepted.size()}});
  auto b = bank_from(stored, m.embed_dim());
  if (!b) throw Error(ErrorKind::kInternal, "text bank: embedding width mismatch");
  return b;
}

std::shared_ptr<const ServingModel> App::activate_version(const std::string& version, const std::string& actor) {
  auto rec = db_->read([&](store::Reader& c) { return store::get_model(c, version); });
  if (!rec) throw Error(ErrorKind::kNotFound, "model version '" + version + "' does not exist");
  fs::path dir = rec->dir;
  if (!dir.is_absolute()) dir = fs::path(config_.data_dir) / dir;
  std::shared_ptr<const ServingModel> m;
  try {
    m = load_serving_model(dir, version);
  } catch (const Error& e) {
    throw Error(ErrorKind::kConflict, "model version '" + version + "' cannot be loaded: " + e.what());
  }
  std::lock_guard lock(bank_mu_);
  m = m->with_bank(bank_for(*m, false));
  const auto previous = model_.get();
  db_->write([&](store::Writer& c) {
    store::set_active_model(c, version);
    store::audit(c, actor, "model.activate", "model:" + version,
                 {{"previous", previous ? nlohmann::json(previous->version) : nlohmann::json()}});
  });
  publish(m);
  {
    std::lock_guard s(state_mu_);
    model_error_.clear();
  }
  log_info("model activated", {{"version", version}, {"actor", actor}});
  return m;
}

void App::captions_changed(const std::vector<std::int64_t>& caption_ids) {
  if (caption_ids.empty()) return;
  try {
    std::lock_guard lock(bank_mu_);
    auto m = model_.get();
    if (m && m->bank) {
      const auto& old = *m->bank;
      const std::set<std::int64_t> ids(caption_ids.begin(), caption_ids.end());
      // The accepted ones among them, embedded in chunks (one E_T pass for an import).
      std::vector<store::CaptionRecord> accepted;
      db_->read([&](store::Reader& c) {
        for (auto id : ids) {
          if (auto cap = store::get_caption(c, id); cap && cap->status == store::CaptionStatus::kAccepted) accepted.push_back(*cap);
        }
      });
      std::vector<std::string> texts;
      for (const auto& cap : accepted) texts.push_back(cap.long_text);
      const Mat emb = m->pipeline->embed_texts(texts);
      const auto changed = [&](const model::BankRowMeta& r) { return r.caption_id && ids.count(*r.caption_id); };
      bool had = false;
      for (std::size_t i = 0; i < old.size() && !had; ++i) had = changed(old.meta(i));
      if (had || !accepted.empty()) {
        std::vector<model::BankRowMeta> metas;
        db_->write([&](store::Writer& c) {
          for (auto id : ids) store::remove_bank_caption(c, id, m->version);
          for (std::size_t i = 0; i < accepted.size(); ++i) {
            store::BankEntry e;
            e.caption_id = accepted[i].id;
            e.text = accepted[i].long_text;
            e.embedding = row_vector(emb, static_cast<Eigen::Index>(i));
            metas.push_back({store::append_bank_entry(c, m->version, e), accepted[i].id});
          }
        });
        auto next = std::make_shared<model::TextBank>(old.without(changed));
        next->add_all(texts, emb, metas);
        publish(m->with_bank(std::move(next)));
      }
    }
  } catch (const std::exception& e) {
    log_warn("text bank not updated after a caption change",
             {{"captions", caption_ids.size()}, {"first", caption_ids.front()}, {"detail", e.what()}});
  }
  maybe_queue_llu("auto");
}

std::optional<std::int64_t> App::maybe_queue_llu(const std::string& actor) {
  std::optional<std::int64_t> id;
  try {
    id = db_->write([&](store::Writer& c) -> std::optional<std::int64_t> {
      if (store::job_pending(c, "llu_update")) return std::nullopt;
      if (store::count_images(c, store::ImageStatus::kCaptioned) < config_.llu_batch) return std::nullopt;
      // When the latest llu_update failed (its quality gate, say), its batch is left out
      // until that changes: the next update waits for |B| other captioned images instead
      // of retrying the same batch forever. The left-out images stay captioned and join
      // a later batch once an update succeeds.
      std::set<std::int64_t> left_out;
      if (const auto last = store::latest_job(c, "llu_update"); last && last->state == store::JobState::kFailed) {
        const auto& p = last->params;
        if (p.is_object() && p.contains("image_ids") && p["image_ids"].is_array()) {
          for (const auto& v : p["image_ids"])
            if (v.is_number_integer()) left_out.insert(v.get<std::int64_t>());
        }
      }
      auto candidates = store::captioned_batch(c, config_.llu_batch + static_cast<int>(left_out.size()));
      std::vector<store::TrainingPair> batch;
      for (auto& p : candidates) {
        if (static_cast<int>(batch.size()) == config_.llu_batch) break;
        if (!left_out.count(p.image_id)) batch.push_back(std::move(p));
      }
      if (static_cast<int>(batch.size()) < config_.llu_batch) return std::nullopt;
      nlohmann::json ids = nlohmann::json::array();
      for (const auto& p : batch) ids.push_back(p.image_id);
      const auto job = store::enqueue_job(c, "llu_update", {{"image_ids", ids}, {"trigger", "buffer"}});
      store::audit(c, actor, "job.create", "job:" + std::to_string(job), {{"kind", "llu_update"}, {"images", ids.size()}});
      return job;
    });
  } catch (const std::exception& e) {
    log_warn("could not queue llu_update", {{"detail", e.what()}});
  }
  if (id) {
    log_info("llu_update queued", {{"job", *id}, {"batch", config_.llu_batch}});
    jobs_->wake();
  }
  return id;
}

}  // namespace olivia::server
