// The daemon's records on top of Database: images (the LLU buffer and uploads) with
// their blobs, captions with provenance and revisions, the audit log, model
// versions, jobs with leases, and the text bank D_T. Every function takes the
// Connection of a db.read()/db.write() transaction, so callers compose them into
// one atomic step.
//
// Blobs: image bytes live as files under <data>/blobs/<sha[0:2]>/<sha>, written to a
// temporary name, fsynced and renamed (BlobStore). SQLite holds only metadata, so the
// database stays small, WAL checkpoints stay cheap and a blob is written once
// whatever number of rows refer to it (dedup by sha256). A row is inserted only after
// its blob is durable; a blob without a row (a crash in between) is harmless and is
// reused by the next upload of the same bytes.
#pragma once

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "olivia/store/database.hpp"

namespace olivia::store {

// ---- blobs ----------------------------------------------------------------------

class BlobStore {
 public:
  explicit BlobStore(std::filesystem::path root);
  // Writes bytes under their sha256 (hex, 64 lower-case digits) unless present.
  void put(const std::string& sha256, const std::string& bytes) const;
  std::string get(const std::string& sha256) const;  // kNotFound when missing
  bool exists(const std::string& sha256) const;
  void remove(const std::string& sha256) const;  // no error when missing
  std::filesystem::path path_for(const std::string& sha256) const;  // throws on a bad sha
  // "" when a file can be created (and removed) under the root now, else why not. A
  // real write, since permission bits say nothing for root or a read-only mount.
  std::string probe_writable() const;

 private:
  std::filesystem::path root_;
};

// Writes a file durably: to path.tmp, fsync, rename, fsync the directory.
void write_file_durably(const std::filesystem::path& path, const std::string& bytes);
// fsyncs a directory (after renames into it).
void fsync_directory(const std::filesystem::path& dir);

// ---- paging ---------------------------------------------------------------------

// Lists are ordered by id; cursor = the last id of the previous page.
struct Page {
  int limit = 100;
  std::optional<std::int64_t> cursor;
};

// ---- images ---------------------------------------------------------------------

struct ImageRecord {
  std::int64_t id = 0;
  std::string sha256, mime;
  int width = 0, height = 0;
  std::int64_t bytes = 0;
  std::optional<std::string> robot_id;
  std::string origin;  // plan, upload, import
  std::string status;  // buffered, captioned, trained, rejected
  std::string created_at;
  nlohmann::json to_json() const;
};

struct NewImage {
  std::string sha256, mime;
  int width = 0, height = 0;
  std::int64_t bytes = 0;
  std::optional<std::string> robot_id;
  std::string origin = "upload";
  std::vector<float> embedding;  // E_I at intake (may be empty)
};

// Inserts unless an image with this sha256 exists. Returns (id, created).
std::pair<std::int64_t, bool> insert_image(Connection& c, const NewImage& img);
std::optional<ImageRecord> get_image(Connection& c, std::int64_t id);
std::optional<ImageRecord> find_image_by_sha(Connection& c, const std::string& sha256);
struct ImageFilter {
  std::optional<std::string> status, robot_id;
};
std::vector<ImageRecord> list_images(Connection& c, const ImageFilter& f, const Page& p);
bool delete_image(Connection& c, std::int64_t id);  // cascades to captions
void set_image_status(Connection& c, std::int64_t id, const std::string& status);
std::int64_t count_images(Connection& c, const std::optional<std::string>& status);
// The most recent `limit` intake embeddings (for near-duplicate checks).
std::vector<std::vector<float>> recent_image_embeddings(Connection& c, int limit);

// ---- captions -------------------------------------------------------------------

struct CaptionRevision {
  int revision = 0;
  std::string long_text, short_text, status, editor, at;
};

struct CaptionRecord {
  std::int64_t id = 0, image_id = 0;
  std::string long_text, short_text, source, status;
  std::optional<std::string> reviewer;
  int revision = 1;
  std::string created_at, updated_at;
  nlohmann::json to_json() const;
};

// Inserts a caption (revision 1) and its first revision row. status: pending or
// accepted. Updates the image's status to captioned when accepted.
CaptionRecord insert_caption(Connection& c, std::int64_t image_id, const std::string& long_text,
                             const std::string& short_text, const std::string& source,
                             const std::string& status, const std::string& editor);
// The caption of this image with exactly these texts and source, if any (idempotent import).
std::optional<CaptionRecord> find_caption(Connection& c, std::int64_t image_id, const std::string& long_text,
                                          const std::string& short_text, const std::string& source);
std::optional<CaptionRecord> get_caption(Connection& c, std::int64_t id);
std::vector<CaptionRevision> caption_revisions(Connection& c, std::int64_t id);
struct CaptionEdit {
  std::optional<std::string> long_text, short_text, status;
};
// Applies an edit as a new revision (the old text stays in caption_revisions).
// Keeps the image's status in step (captioned while it has an accepted caption).
CaptionRecord update_caption(Connection& c, std::int64_t id, const CaptionEdit& edit, const std::string& editor);
struct CaptionFilter {
  std::optional<std::string> status, source;
  std::optional<std::int64_t> image_id;
};
std::vector<CaptionRecord> list_captions(Connection& c, const CaptionFilter& f, const Page& p);
// Recomputes images.status from its captions (buffered <-> captioned); trained and
// rejected images are left alone.
void refresh_image_status(Connection& c, std::int64_t image_id);
// Images with status captioned, oldest first, each with one accepted caption.
struct TrainingPair {
  std::int64_t image_id, caption_id;
  std::string sha256, long_text, short_text;
};
std::vector<TrainingPair> captioned_batch(Connection& c, int limit);
std::vector<TrainingPair> training_pairs_for(Connection& c, const std::vector<std::int64_t>& image_ids);
// Accepted captions (for D_T), oldest first.
struct AcceptedCaption {
  std::int64_t id;
  std::string long_text;
};
std::vector<AcceptedCaption> accepted_captions(Connection& c);

// ---- API tokens -----------------------------------------------------------------
// Only the sha256 of a token is stored. Roles are the strings robot, operator, admin
// (the table's CHECK); names are validated by the server before they get here.

struct TokenRecord {
  std::int64_t id = 0;
  std::string name, role, hash, created_at;
  std::optional<std::string> revoked_at;
};
// kConflict when a live token has this name; a revoked one of that name is replaced.
void insert_token(Connection& c, const std::string& name, const std::string& role, const std::string& hash);
bool revoke_token(Connection& c, const std::string& name);  // false when no live token has it
std::optional<TokenRecord> live_token(Connection& c, const std::string& name);
std::vector<TokenRecord> list_tokens(Connection& c, bool live_only);

// ---- audit ----------------------------------------------------------------------

void audit(Connection& c, const std::string& actor, const std::string& action, const std::string& subject,
           const nlohmann::json& detail = nlohmann::json::object());
struct AuditEntry {
  std::int64_t id;
  std::string at, actor, action, subject;
  nlohmann::json detail;
};
std::vector<AuditEntry> list_audit(Connection& c, const Page& p);

// ---- model versions -------------------------------------------------------------

struct ModelRecord {
  std::string version, dir;
  std::optional<std::string> parent;
  nlohmann::json card;
  bool active = false;
  std::string created_at;
  nlohmann::json to_json() const;
};

void insert_model(Connection& c, const ModelRecord& m);  // kConflict when the version exists
std::optional<ModelRecord> get_model(Connection& c, const std::string& version);
std::vector<ModelRecord> list_models(Connection& c);
std::optional<ModelRecord> active_model(Connection& c);
void set_active_model(Connection& c, const std::string& version);  // kNotFound when unknown
// The next free "vNNNN" name.
std::string next_model_version(Connection& c);

// ---- jobs -----------------------------------------------------------------------

struct JobRecord {
  std::int64_t id = 0;
  std::string kind, state;
  nlohmann::json params, metrics;
  double progress = 0;
  std::int64_t step = 0;
  std::optional<double> loss;
  std::optional<std::string> error;
  int attempts = 0;
  std::optional<std::string> lease_owner;
  std::optional<double> lease_until, heartbeat_at;
  bool cancel_requested = false;
  std::string created_at;
  std::optional<std::string> started_at, finished_at;
  bool finished() const { return state == "succeeded" || state == "failed" || state == "cancelled"; }
  nlohmann::json to_json() const;
};

bool valid_job_kind(const std::string& kind);
std::int64_t enqueue_job(Connection& c, const std::string& kind, const nlohmann::json& params);
std::optional<JobRecord> get_job(Connection& c, std::int64_t id);
struct JobFilter {
  std::optional<std::string> state, kind;
};
std::vector<JobRecord> list_jobs(Connection& c, const JobFilter& f, const Page& p);
// True when a job of this kind is queued or running.
bool job_pending(Connection& c, const std::string& kind);
// Takes the oldest queued job: state running, lease to `owner` until now + lease_s.
std::optional<JobRecord> claim_next_job(Connection& c, const std::string& owner, double now, double lease_s);
// Extends the lease and records progress. Returns false when the lease is no longer
// ours (the job was recovered elsewhere) — the worker must stop.
bool heartbeat_job(Connection& c, std::int64_t id, const std::string& owner, double now, double lease_s,
                   double progress, std::int64_t step, std::optional<double> loss);
void finish_job(Connection& c, std::int64_t id, const std::string& state, const nlohmann::json& metrics,
                const std::optional<std::string>& error);
// queued -> cancelled at once; running -> cancel_requested (the worker stops at its
// next step). Returns the job's state after the call; nullopt when unknown.
std::optional<std::string> request_cancel(Connection& c, std::int64_t id);
bool cancel_requested(Connection& c, std::int64_t id);
// Jobs left running by an owner other than `owner` whose lease has expired (or every
// running job not ours when force): requeued while attempts < max_attempts, else
// failed. Returns how many were recovered.
int recover_jobs(Connection& c, const std::string& owner, double now, int max_attempts, bool force);

// ---- text bank D_T --------------------------------------------------------------

struct BankEntry {
  std::int64_t id = 0;
  std::optional<std::int64_t> caption_id;  // nullopt: a seed caption
  std::string text;
  std::vector<float> embedding;  // L2-normalised E_T
};
// Replaces every entry of `model_version` with `entries` (ids assigned).
void replace_bank(Connection& c, const std::string& model_version, const std::vector<BankEntry>& entries);
std::int64_t append_bank_entry(Connection& c, const std::string& model_version, const BankEntry& e);
std::vector<BankEntry> load_bank(Connection& c, const std::string& model_version);
std::int64_t bank_size(Connection& c, const std::string& model_version);
void remove_bank_caption(Connection& c, std::int64_t caption_id);  // every version

// float vectors <-> BLOBs (little-endian float32)
std::string floats_to_blob(const std::vector<float>& v);
std::vector<float> blob_to_floats(const std::string& b);

}  // namespace olivia::store
