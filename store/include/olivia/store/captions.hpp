// Tables `captions` and `caption_revisions`: captions with provenance and revisions,
// and the (image, accepted caption) pairs fine-tuning learns from.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "olivia/store/images.hpp"

namespace olivia::store {

enum class CaptionStatus { kPending, kAccepted, kRejected };
const char* to_string(CaptionStatus s) noexcept;
std::optional<CaptionStatus> parse_caption_status(std::string_view s) noexcept;
NLOHMANN_JSON_SERIALIZE_ENUM(CaptionStatus, {{CaptionStatus::kPending, "pending"},
                                             {CaptionStatus::kAccepted, "accepted"},
                                             {CaptionStatus::kRejected, "rejected"}})

struct CaptionRevision {
  int revision = 0;
  std::string long_text, short_text;
  CaptionStatus status = CaptionStatus::kPending;
  std::string editor, at;
};

struct CaptionRecord {
  std::int64_t id = 0, image_id = 0;
  std::string long_text, short_text, source;
  CaptionStatus status = CaptionStatus::kPending;
  std::optional<std::string> reviewer;
  int revision = 1;
  std::string created_at, updated_at;
  nlohmann::json to_json() const;
};

// Inserts a caption (revision 1) and its first revision row. Updates the image's
// status to captioned when accepted. kNotFound when the image does not exist.
CaptionRecord insert_caption(Writer& w, std::int64_t image_id, const std::string& long_text,
                             const std::string& short_text, const std::string& source,
                             CaptionStatus status, const std::string& editor);
// The caption of this image with exactly these texts and source, if any (idempotent import).
std::optional<CaptionRecord> find_caption(Reader& r, std::int64_t image_id,
                                          const std::string& long_text,
                                          const std::string& short_text, const std::string& source);
// True when the image has a caption from `source` that is not rejected.
bool has_live_caption_from(Reader& r, std::int64_t image_id, const std::string& source);
std::optional<CaptionRecord> get_caption(Reader& r, std::int64_t id);
std::vector<CaptionRevision> caption_revisions(Reader& r, std::int64_t id);
struct CaptionEdit {
  std::optional<std::string> long_text, short_text;
  std::optional<CaptionStatus> status;
};
// Applies an edit as a new revision (the old text stays in caption_revisions).
// Keeps the image's status in step (captioned while it has an accepted caption).
CaptionRecord update_caption(Writer& w, std::int64_t id, const CaptionEdit& edit,
                             const std::string& editor);
struct CaptionFilter {
  std::optional<CaptionStatus> status;
  std::optional<std::string> source;
  std::optional<std::int64_t> image_id;
};
std::vector<CaptionRecord> list_captions(Reader& r, const CaptionFilter& f, const Page& p);
// Recomputes images.status from its captions (buffered <-> captioned); trained and
// rejected images are left alone.
void refresh_image_status(Writer& w, std::int64_t image_id);

// An image with its newest accepted caption.
struct TrainingPair {
  std::int64_t image_id, caption_id;
  std::string sha256, long_text, short_text;
};
// Images with status captioned, oldest first, up to `limit`.
std::vector<TrainingPair> captioned_batch(Reader& r, int limit);
// Every image whose status is one of `statuses`, oldest first.
std::vector<TrainingPair> training_pairs_with_status(Reader& r,
                                                     const std::vector<ImageStatus>& statuses);
// These images, in this order (those without an accepted caption left out).
std::vector<TrainingPair> training_pairs_for(Reader& r, const std::vector<std::int64_t>& image_ids);
// Accepted captions (for D_T), oldest first.
struct AcceptedCaption {
  std::int64_t id;
  std::string long_text;
};
std::vector<AcceptedCaption> accepted_captions(Reader& r);

}  // namespace olivia::store
