// ModelService: the served version, its D_T, activation and the commit of fine-tunes.
#include "olivia/server/model_service.hpp"

#include <unistd.h>

#include <chrono>
#include <set>

#include "olivia/base/file_io.hpp"
#include "olivia/model/pipeline.hpp"
#include "olivia/server/jobs.hpp"
#include "olivia/server/log.hpp"
#include "olivia/store/audit.hpp"
#include "olivia/store/bank.hpp"
#include "olivia/store/captions.hpp"
#include "olivia/store/images.hpp"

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

// The newest audit row at the start of a fine-tuning job. Every activation (an
// operator's, a rollback, a job's own) writes a "model.activate" row in the transaction
// that changes the active version, under the swap lock; rows after this one are
// activations that happened while the job ran.

// The last model activation logged after audit row `since`, if any.
std::optional<store::AuditEntry> activation_since(store::Reader& c, std::int64_t since) {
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

}  // namespace

ModelService::ModelService(const ServerConfig& config, store::Database& db) : config_(config), db_(db) {}

ModelService::~ModelService() { wait_load(); }

std::shared_ptr<const ServingModel> ModelService::current() const {
  std::lock_guard lock(mu_);
  return model_;
}

std::shared_ptr<const ServingModel> ModelService::serving() const {
  std::lock_guard lock(mu_);
  if (!model_) throw Error(ErrorKind::kUnavailable, load_error_.empty() ? "no model loaded" : load_error_);
  return model_;
}

std::string ModelService::load_error() const {
  std::lock_guard lock(mu_);
  return model_ ? std::string() : load_error_;
}

void ModelService::publish(std::shared_ptr<const ServingModel> m) {
  std::lock_guard lock(mu_);
  model_ = std::move(m);
  load_error_.clear();
}

fs::path ModelService::models_dir() const { return fs::path(config_.data_dir) / "models"; }

std::vector<store::ModelRecord> ModelService::list() const {
  return db_.read([](store::Reader& c) { return store::list_models(c); });
}

std::optional<store::ModelRecord> ModelService::get(const std::string& version) const {
  return db_.read([&](store::Reader& c) { return store::get_model(c, version); });
}

fs::path ModelService::resolve_model_dir(std::string& version, bool& from_store) const {
  from_store = false;
  if (!config_.model_dir.empty()) {
    version = fs::path(config_.model_dir).filename().string();
    return config_.model_dir;
  }
  const auto active = db_.read([](store::Reader& r) { return store::active_model(r); });
  if (active) {
    from_store = true;
    version = active->version;
    fs::path dir = active->dir;
    return dir.is_absolute() ? dir : fs::path(config_.data_dir) / dir;
  }
  version = "default";
  return OLIVIA_DEFAULT_MODEL_DIR;
}

std::shared_ptr<const ServingModel> ModelService::load_fallback(const std::string& failed, const std::string& reason) {
  // The active version's ancestors first (what it was fine-tuned from), then every
  // other stored version, newest first.
  auto candidates = db_.read([&](store::Reader& c) {
    std::vector<store::ModelRecord> out;
    std::set<std::string> seen{failed};
    auto rec = store::get_model(c, failed);
    while (rec && rec->parent && !seen.count(*rec->parent)) {
      seen.insert(*rec->parent);
      rec = store::get_model(c, *rec->parent);
      if (rec) out.push_back(*rec);
    }
    auto all = store::list_models(c);
    for (auto it = all.rbegin(); it != all.rend(); ++it) {
      if (seen.insert(it->version).second) out.push_back(*it);
    }
    return out;
  });
  log_error("the active model version cannot be loaded; trying the others", {{"version", failed}, {"reason", reason}});
  for (const auto& rec : candidates) {
    fs::path dir = rec.dir;
    if (!dir.is_absolute()) dir = fs::path(config_.data_dir) / dir;
    try {
      auto m = load_serving_model(fs::absolute(dir), rec.version);
      db_.write([&](store::Writer& c) {
        store::set_active_model(c, rec.version);
        store::audit(c, "startup", "model.activate", "model:" + rec.version,
                     {{"fallback_from", failed}, {"reason", reason.substr(0, 500)}});
      });
      log_warn("serving a fallback model version", {{"version", rec.version}, {"instead_of", failed}});
      return m;
    } catch (const std::exception& e) {
      log_warn("fallback version cannot be loaded either", {{"version", rec.version}, {"reason", e.what()}});
    }
  }
  throw Error(ErrorKind::kUnavailable, "active version '" + failed + "' cannot be loaded (" + reason +
                                           ") and no other stored version loads");
}

void ModelService::start_load(std::function<void()> after) {
  wait_load();
  loader_ = std::thread([this, after = std::move(after)] {
    std::string version;
    try {
      bool from_store = false;
      auto dir = fs::absolute(resolve_model_dir(version, from_store));
      auto t0 = std::chrono::steady_clock::now();
      std::shared_ptr<const ServingModel> m;
      try {
        m = load_serving_model(dir, version);
      } catch (const std::exception& e) {
        if (!from_store) throw;  // --model or the default: what the operator asked for, or nothing
        m = load_fallback(version, e.what());
        version = m->version;
        dir = m->dir;
      }
      if (!from_store) {
        // Register the version (the bundled default or --model) so that fine-tunes have
        // a parent and a rollback target.
        db_.write([&](store::Writer& c) {
          if (!store::get_model(c, version)) {
            store::ModelRecord rec;
            rec.version = version;
            rec.dir = dir.string();
            rec.card = m->card();
            store::insert_model(c, rec);
          }
          auto act = store::active_model(c);
          if (!act || act->version != version) {
            store::set_active_model(c, version);
            store::audit(c, "startup", "model.activate", "model:" + version, {{"dir", dir.string()}});
          }
        });
      }
      {
        std::lock_guard lock(swap_mu_);
        m = m->with_bank(bank_for(*m, false));
        publish(m);
      }
      double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      log_info("model loaded", {{"version", version}, {"dir", dir.string()}, {"ms", ms}});
    } catch (const std::exception& e) {
      {
        std::lock_guard lock(mu_);
        load_error_ = std::string("no model loaded: ") + e.what();
      }
      log_warn("model not loaded", {{"reason", e.what()}});
    }
    if (after) after();
  });
}

void ModelService::wait_load() {
  if (loader_.joinable()) loader_.join();
}

std::shared_ptr<const model::TextBank> ModelService::bank_for(const ServingModel& m, bool rebuild) {
  if (!rebuild) {
    auto rows = db_.read([&](store::Reader& c) { return store::load_bank(c, m.version); });
    if (!rows.empty()) {
      if (auto b = bank_from(rows, m.embed_dim())) return b;
      log_warn("stored text bank does not match the model's width; rebuilding", {{"version", m.version}});
    }
  }
  // Seeds: those already chosen for an earlier bank (so D_T keeps its subset across
  // versions), else a randomised subset of --bank-seed or the version's bank.jsonl.
  std::vector<std::string> seeds = db_.read([](store::Reader& r) { return store::latest_bank_seeds(r); });
  if (seeds.empty()) {
    std::vector<std::string> all =
        !config_.bank_seed.empty() ? read_seed_captions(config_.bank_seed) : m.pipeline->bank().captions();
    seeds = random_subset(std::move(all), static_cast<std::size_t>(config_.bank_size), 20240917);
  }
  auto accepted = db_.read([](store::Reader& c) { return store::accepted_captions(c); });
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
  auto stored = db_.write([&](store::Writer& c) {
    store::replace_bank(c, m.version, rows);
    return store::load_bank(c, m.version);
  });
  log_info("text bank built", {{"version", m.version}, {"seed", seeds.size()}, {"accepted", accepted.size()}});
  auto b = bank_from(stored, m.embed_dim());
  if (!b) throw Error(ErrorKind::kInternal, "text bank: embedding width mismatch");
  return b;
}

std::shared_ptr<const ServingModel> ModelService::activate(const std::string& version, const std::string& actor) {
  auto rec = db_.read([&](store::Reader& c) { return store::get_model(c, version); });
  if (!rec) throw Error(ErrorKind::kNotFound, "model version '" + version + "' does not exist");
  fs::path dir = rec->dir;
  if (!dir.is_absolute()) dir = fs::path(config_.data_dir) / dir;
  std::shared_ptr<const ServingModel> m;
  try {
    m = load_serving_model(dir, version);
  } catch (const Error& e) {
    throw Error(ErrorKind::kConflict, "model version '" + version + "' cannot be loaded: " + e.what());
  }
  std::lock_guard lock(swap_mu_);
  m = m->with_bank(bank_for(*m, false));
  const auto previous = current();
  db_.write([&](store::Writer& c) {
    store::set_active_model(c, version);
    store::audit(c, actor, "model.activate", "model:" + version,
                 {{"previous", previous ? nlohmann::json(previous->version) : nlohmann::json()}});
  });
  publish(m);
  log_info("model activated", {{"version", version}, {"actor", actor}});
  return m;
}

std::shared_ptr<const ServingModel> ModelService::rebuild_bank() {
  std::lock_guard lock(swap_mu_);
  auto m = serving();  // under the lock: the version served now, not one swapped out meanwhile
  auto next = m->with_bank(bank_for(*m, true));
  publish(next);
  return next;
}

void ModelService::update_bank(const std::vector<std::int64_t>& caption_ids) {
  if (caption_ids.empty()) return;
  try {
    std::lock_guard lock(swap_mu_);
    auto m = current();
    if (m && m->bank) {
      const auto& old = *m->bank;
      const std::set<std::int64_t> ids(caption_ids.begin(), caption_ids.end());
      // The accepted ones among them, embedded in chunks (one E_T pass for an import).
      std::vector<store::CaptionRecord> accepted;
      db_.read([&](store::Reader& c) {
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
        db_.write([&](store::Writer& c) {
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
}

// Writes the new version into models/.tmp-<version>-<pid>, fsyncs, renames it into place.
// A daemon killed during an earlier write of this version left its temporary directory,
// or, killed between the rename and the store's INSERT, the version's directory itself:
// the store does not list the version, so nothing refers to either and both are removed
// (otherwise every later update would stop on "exists").
fs::path ModelService::write_version(const ServingModel& parent, model::ClipModel& clip,
                                     const std::string& version, const nlohmann::json& card) {
  const fs::path root = models_dir();
  fs::create_directories(root);
  const fs::path tmp = root / (".tmp-" + version + "-" + std::to_string(::getpid()));
  const fs::path final_dir = root / version;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(root)) {
    if (e.path().filename().string().rfind(".tmp-" + version + "-", 0) == 0)
      fs::remove_all(e.path(), ec);
  }
  if (fs::exists(final_dir)) {
    if (db_.read([&](store::Reader& c) { return store::get_model(c, version).has_value(); })) {
      throw Error(ErrorKind::kConflict, "model directory " + final_dir.string() + " exists");
    }
    log_warn("removing an unregistered model directory left by an interrupted update",
             {{"dir", final_dir.string()}});
    fs::remove_all(final_dir);
  }
  model::write_child_version(parent.dir, tmp, clip.parameters(), card);
  fs::rename(tmp, final_dir);
  olivia::fsync_directory(root);
  return final_dir;
}

ModelService::FinetuneStart ModelService::begin_finetune() {
  std::lock_guard lock(swap_mu_);
  FinetuneStart from;
  from.parent = serving();
  from.audit_mark = db_.read([](store::Reader& c) { return store::last_audit_id(c); });
  return from;
}

std::string ModelService::commit_finetuned(std::int64_t job_id, const std::function<void()>& check,
                                           const FinetuneStart& from, model::ClipModel& clip,
                                           nlohmann::json& metrics, const std::vector<std::int64_t>& image_ids,
                                           const std::string& kind) {
  const auto& parent = from.parent;
  const std::int64_t audit_mark = from.audit_mark;
  const std::string version =
      db_.read([](store::Reader& c) { return store::next_model_version(c); });
  nlohmann::json card = parent->card().is_object() ? parent->card() : nlohmann::json::object();
  card["version"] = version;
  card["parent"] = parent->version;
  card["created_by"] = kind + " job " + std::to_string(job_id);
  card["metrics"] = metrics;
  card["trained_images"] = image_ids;
  card["created_at"] = std::to_string(static_cast<long long>(unix_now()));
  const fs::path dir = write_version(*parent, clip, version, card);
  db_.write([&](store::Writer& c) {
    store::ModelRecord rec;
    rec.version = version;
    rec.dir = fs::relative(dir, config_.data_dir).string();
    rec.parent = parent->version;
    rec.card = card;
    store::insert_model(c, rec);
  });
  metrics["model_version"] = version;
  if (check) check();

  // D_T rebuilt with the new F_T, then the swap; the batch is marked trained. The
  // check and the swap run under the swap lock, as activate() does.
  auto next = load_serving_model(dir, version);
  {
    std::lock_guard lock(swap_mu_);
    const auto now_serving = current();
    const auto activation =
        db_.read([&](store::Reader& c) { return activation_since(c, audit_mark); });
    if (activation || !now_serving || now_serving->version != parent->version) {
      const std::string now = now_serving ? now_serving->version : std::string("none");
      const std::string reason = now != parent->version
                                     ? "the active version changed from " + parent->version +
                                           " to " + now + " while the job ran"
                                     : parent->version + " was activated again while the job ran";
      metrics["activated"] = false;
      metrics["reason"] = reason +
                          (activation ? " (by " + activation->actor + ")" : std::string()) + "; " +
                          version + " is registered, not activated";
      metrics["active_version"] = now;
      log_warn(
          kind + " registered a new version without activating it",
          {{"version", version}, {"parent", parent->version}, {"active", now}, {"reason", reason}});
      return version;
    }
    next = next->with_bank(bank_for(*next, true));
    db_.write([&](store::Writer& c) {
      store::set_active_model(c, version);
      store::audit(c, "job:" + std::to_string(job_id), "model.activate", "model:" + version,
                   {{"previous", parent->version}, {"reason", kind}});
      for (auto id : image_ids) store::set_image_status(c, id, store::ImageStatus::kTrained);
    });
    publish(next);
  }
  metrics["activated"] = true;
  metrics["bank_size"] = next->bank->size();
  log_info(kind + " activated a new version", {{"version", version}, {"parent", parent->version}});
  return version;
}

}  // namespace olivia::server
