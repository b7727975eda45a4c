// The model service: which version serves and its text bank D_T. It loads a version at
// start-up (falling back to an ancestor when the store's active one cannot load),
// activates stored versions (hot swap, rollback), keeps D_T in step with accepted
// captions, and commits what a fine-tuning job produced (a new immutable version
// written, registered, its D_T embedded, swapped in). Every swap goes through one lock,
// so an activation, a change of D_T and a job's commit never interleave; plans in
// flight finish on the ServingModel they hold.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "olivia/server/config.hpp"
#include "olivia/server/engine.hpp"
#include "olivia/store/database.hpp"
#include "olivia/store/models.hpp"

namespace olivia::server {

class ModelService {
 public:
  ModelService(const ServerConfig& config, store::Database& db);
  ~ModelService();
  ModelService(const ModelService&) = delete;
  ModelService& operator=(const ModelService&) = delete;

  // The served model; null while none is loaded.
  std::shared_ptr<const ServingModel> current() const;
  // The served model, or Error(kUnavailable) (503) saying why there is none.
  std::shared_ptr<const ServingModel> serving() const;
  // Why no model serves ("" while one does).
  std::string load_error() const;

  // Loads the model on a background thread (--model, else the store's active version
  // with its fallbacks, else the bundled default), then calls `after` (the job runner
  // starts there, whether or not a model loaded).
  void start_load(std::function<void()> after);
  void wait_load();  // joins the loader (tests, shutdown)

  // Model versions as the store lists them, and one of them.
  std::vector<store::ModelRecord> list() const;
  std::optional<store::ModelRecord> get(const std::string& version) const;
  // Loads a stored version, attaches its bank, marks it active (audit log) and swaps it
  // in. Error(kNotFound) for an unknown version, kConflict when it cannot load.
  std::shared_ptr<const ServingModel> activate(const std::string& version, const std::string& actor);
  // D_T embedded again with the served F_T and swapped in (the rebuild_bank job).
  std::shared_ptr<const ServingModel> rebuild_bank();
  // After captions changed (accepted, edited, rejected, deleted): their rows of D_T
  // replaced by the accepted ones among them, one new D_T for the whole list.
  void update_bank(const std::vector<std::int64_t>& caption_ids);

  // What a fine-tuning job starts from: the served version and the audit mark
  // commit_finetuned() compares with, read together under the swap lock (no activation
  // can fall between them).
  struct FinetuneStart {
    std::shared_ptr<const ServingModel> parent;
    std::int64_t audit_mark = 0;
  };
  FinetuneStart begin_finetune();
  // The end of a fine-tuning job whose gate passed: a new immutable version written
  // beside the others (temporary directory, fsync, rename) and registered; then, unless
  // the active version changed while the job ran, D_T rebuilt with the new F_T, the
  // swap, and the images trained on marked trained. An activation during the job (an
  // operator's rollback, say) wins: the child is registered, not activated, its images
  // stay captioned, and `metrics` says why ("activated": false, "reason"). `check` runs
  // between the steps (it throws to stop the job). Returns the new version's name.
  std::string commit_finetuned(std::int64_t job_id, const std::function<void()>& check, const FinetuneStart& from,
                               model::ClipModel& clip, nlohmann::json& metrics,
                               const std::vector<std::int64_t>& image_ids, const std::string& kind);

  std::filesystem::path models_dir() const;  // DATA/models: versions the daemon wrote

 private:
  // D_T for `m`: the stored bank of its version, else seed captions (those chosen for an
  // earlier bank, else a randomised subset of --bank-seed or the version's bank.jsonl,
  // size --bank-size) plus every accepted caption, embedded with m's F_T and stored.
  std::shared_ptr<const model::TextBank> bank_for(const ServingModel& m, bool rebuild);
  std::filesystem::path resolve_model_dir(std::string& version, bool& from_store) const;
  // After the store's active version failed to load at start-up: its ancestors, then
  // the other versions newest first; the first that loads becomes active (audited).
  std::shared_ptr<const ServingModel> load_fallback(const std::string& failed, const std::string& reason);
  std::filesystem::path write_version(const ServingModel& parent, model::ClipModel& clip,
                                      const std::string& version, const nlohmann::json& card);
  void publish(std::shared_ptr<const ServingModel> m);

  const ServerConfig& config_;
  store::Database& db_;
  std::mutex swap_mu_;  // serialises changes to D_T and model swaps
  mutable std::mutex mu_;  // guards model_ and load_error_
  std::shared_ptr<const ServingModel> model_;
  std::string load_error_ = "model not loaded yet";
  std::thread loader_;
};

}  // namespace olivia::server
