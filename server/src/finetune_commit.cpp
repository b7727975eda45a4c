// The fine-tuning jobs' shared plumbing: the version they start from, and the commit of
// a result whose gate passed (a new immutable version written and registered, D_T
// rebuilt with its F_T, the hot swap). A swap never undoes an activation made while the
// job ran (commit_finetuned below). The Eq. 3 and Eq. 4 steps, the retrieval evaluation
// and the LLU gate are model/finetune.hpp's, shared with `olivia train` and
// `olivia eval --table2`.
#include <unistd.h>

#include <algorithm>
#include <optional>

#include "finetune_jobs.hpp"
#include "olivia/base/file_io.hpp"
#include "olivia/model/pipeline.hpp"
#include "olivia/server/app.hpp"
#include "olivia/server/log.hpp"
#include "olivia/store/audit.hpp"
#include "olivia/store/images.hpp"
#include "olivia/store/models.hpp"

namespace olivia::server {

namespace fs = std::filesystem;

PairSet load_pairs(const App& app, const ServingModel& m,
                   const std::vector<store::TrainingPair>& pairs) {
  PairSet s;
  std::vector<std::string> texts, shorts;
  for (const auto& p : pairs) {
    std::string bytes;
    try {
      bytes = app.blobs().get(p.sha256);
    } catch (const std::exception&) {
      continue;  // a deleted blob: skip the pair
    }
    auto chw = model::preprocess_image(reinterpret_cast<const std::uint8_t*>(bytes.data()),
                                       bytes.size(), m.pipeline->preprocess_config());
    s.pairs.images.insert(s.pairs.images.end(), chw.begin(), chw.end());
    texts.push_back(p.long_text);
    shorts.push_back(p.short_text.empty() ? p.long_text : p.short_text);
    s.image_ids.push_back(p.image_id);
    ++s.pairs.n;
  }
  s.pairs.long_tokens = m.pipeline->tokenize(texts);
  s.pairs.short_tokens = m.pipeline->tokenize(shorts);
  return s;
}

model::FineTuneSettings job_settings(const ServerConfig& config, const nlohmann::json& params) {
  model::FineTuneSettings s;
  s.lr = static_cast<float>(params.value("lr", config.llu_lr));
  s.llu_steps = params.value("steps", config.llu_steps);
  s.max_probe_drop = config.llu_probe_drop;
  return s;
}

namespace {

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

// Writes the new version into models/.tmp-<version>-<pid>, fsyncs, renames it into place.
// A daemon killed during an earlier write of this version left its temporary directory,
// or, killed between the rename and the store's INSERT, the version's directory itself:
// the store does not list the version, so nothing refers to either and both are removed
// (otherwise every later update would stop on "exists").
fs::path write_version(App& app, const ServingModel& parent, model::ClipModel& clip,
                       const std::string& version, const nlohmann::json& card) {
  const fs::path root = app.models_dir();
  fs::create_directories(root);
  const fs::path tmp = root / (".tmp-" + version + "-" + std::to_string(::getpid()));
  const fs::path final_dir = root / version;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(root)) {
    if (e.path().filename().string().rfind(".tmp-" + version + "-", 0) == 0)
      fs::remove_all(e.path(), ec);
  }
  if (fs::exists(final_dir)) {
    if (app.db().read([&](store::Reader& c) { return store::get_model(c, version).has_value(); })) {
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

}  // namespace

// The version a fine-tuning job starts from and the audit mark commit() compares
// with, read together under the swap lock (no activation can fall between them).
App::FinetuneStart App::begin_finetune() {
  std::lock_guard lock(bank_mu_);
  FinetuneStart from;
  from.parent = serving();
  from.audit_mark = db_->read([](store::Reader& c) { return store::last_audit_id(c); });
  return from;
}

// The end of a fine-tuning job whose gate passed: a new immutable version written
// beside the others (temporary directory, fsync, rename) and registered; then, unless
// the active version was changed while the job ran, D_T rebuilt with the new F_T and
// the swap, and the images trained on are marked trained. An activation during the
// job (an operator's rollback, say) wins: the child is registered, not activated, its
// images stay captioned, and the result says why ("activated": false, "reason").
// `from.audit_mark` is last_audit_id() at the job's start.
std::string App::commit_finetuned(JobContext& ctx, const FinetuneStart& from,
                                  model::ClipModel& clip, nlohmann::json& metrics,
                                  const std::vector<std::int64_t>& image_ids,
                                  const std::string& kind) {
  const auto& parent = from.parent;
  const std::int64_t audit_mark = from.audit_mark;
  const std::string version =
      db_->read([](store::Reader& c) { return store::next_model_version(c); });
  nlohmann::json card = parent->card().is_object() ? parent->card() : nlohmann::json::object();
  card["version"] = version;
  card["parent"] = parent->version;
  card["created_by"] = kind + " job " + std::to_string(ctx.job().id);
  card["metrics"] = metrics;
  card["trained_images"] = image_ids;
  card["created_at"] = std::to_string(static_cast<long long>(unix_now()));
  const fs::path dir = write_version(*this, *parent, clip, version, card);
  db_->write([&](store::Writer& c) {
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
    const auto activation =
        db_->read([&](store::Reader& c) { return activation_since(c, audit_mark); });
    if (activation || !current || current->version != parent->version) {
      const std::string now = current ? current->version : std::string("none");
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
    db_->write([&](store::Writer& c) {
      store::set_active_model(c, version);
      store::audit(c, "job:" + std::to_string(ctx.job().id), "model.activate", "model:" + version,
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
