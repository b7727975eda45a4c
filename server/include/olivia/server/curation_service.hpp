// The curation service: the frames the daemon keeps (uploads and the LLU buffer's) and
// the captions for them, with revisions, import and export; the size of D_T; the
// rebuild and teacher jobs an operator asks for. Every change of a caption keeps D_T in
// step (ModelService::update_bank) and may queue an llu_update
// (JobService::maybe_queue_llu). Errors are olivia::Error with the field named
// (kNotFound for an unknown id).
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "olivia/server/config.hpp"
#include "olivia/server/job_service.hpp"
#include "olivia/server/llu_buffer.hpp"
#include "olivia/server/model_service.hpp"
#include "olivia/store/blobs.hpp"
#include "olivia/store/captions.hpp"
#include "olivia/store/database.hpp"
#include "olivia/store/images.hpp"

namespace olivia::server {

class CurationService {
 public:
  CurationService(const ServerConfig& config, store::Database& db, const store::BlobStore& blobs, ModelService& models,
                  JobService& jobs);

  // ---- images ----
  // A validated upload without its pixels: what storing it needs (the decoded frame is
  // dropped as soon as it is embedded, so a batch never holds more than one). Its E_I is
  // the served F_I's; empty while no model is loaded.
  using Upload = BufferedFrame;
  // Decodes and checks one upload (`name`: the field it came in, for errors).
  Upload check_upload(std::string bytes, const std::string& name) const;
  // Stores a checked upload (the blob durable before the row that names it): the record
  // and whether it is new (an image of the same sha256 is not stored twice).
  std::pair<store::ImageRecord, bool> store_upload(const Upload& u, const std::optional<std::string>& robot,
                                                   const std::string& origin, const std::string& actor);
  std::vector<store::ImageRecord> list_images(const store::ImageFilter& f, const store::Page& p) const;
  store::ImageRecord image(std::int64_t id) const;
  // An image with its captions (at most 1,000).
  std::pair<store::ImageRecord, std::vector<store::CaptionRecord>> image_with_captions(std::int64_t id) const;
  std::string image_bytes(const store::ImageRecord& img) const;  // kNotFound when the blob is gone
  // Deletes an image, its captions and its blob; D_T loses their rows.
  void delete_image(std::int64_t id, const std::string& actor);

  // ---- captions ----
  struct NewCaption {
    std::string long_text, short_text, source;
    store::CaptionStatus status = store::CaptionStatus::kPending;
  };
  store::CaptionRecord add_caption(std::int64_t image_id, const NewCaption& c, const std::string& actor);
  // One line of an import: the image by id or by sha256; an identical caption already
  // stored is not stored again (the record and false). D_T is not touched: call
  // captions_changed() once with the new ids (one E_T pass for the whole import).
  std::pair<store::CaptionRecord, bool> import_caption(std::optional<std::int64_t> image_id,
                                                       const std::string& image_sha256, const NewCaption& c,
                                                       const std::string& actor, const std::string& error_prefix);
  void captions_changed(const std::vector<std::int64_t>& caption_ids);
  std::vector<store::CaptionRecord> list_captions(const store::CaptionFilter& f, const store::Page& p) const;
  // Every caption the filter selects, one JSON object a line, with its image's sha256
  // and its number of revisions.
  std::string export_captions(const store::CaptionFilter& f) const;
  std::pair<store::CaptionRecord, std::vector<store::CaptionRevision>> caption_with_revisions(std::int64_t id) const;
  // A new revision (or a status change: accept, reject, reopen), audited.
  void edit_caption(std::int64_t id, const store::CaptionEdit& e, const std::string& actor);

  // ---- D_T and the jobs an operator starts here ----
  struct BankInfo {
    std::string model_version;
    std::size_t size = 0, seeds = 0;
    int dim = 0;
  };
  BankInfo bank() const;  // Error(kUnavailable) while no model is loaded
  store::JobRecord rebuild_bank(const std::string& actor) {
    return jobs_.create("rebuild_bank", nlohmann::json::object(), actor);
  }
  store::JobRecord teacher_run(const nlohmann::json& params, const std::string& actor) {
    return jobs_.create("teacher_run", params, actor);
  }

 private:
  const ServerConfig& config_;
  store::Database& db_;
  const store::BlobStore& blobs_;
  ModelService& models_;
  JobService& jobs_;
};

}  // namespace olivia::server
