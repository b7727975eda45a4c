// Table `images`: the LLU buffer and uploads (bytes in BlobStore, metadata here).
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "olivia/store/database.hpp"

namespace olivia::store {

// buffered: waiting for a caption; captioned: has an accepted caption; trained: an
// LLU update learned from it; rejected: an operator set it aside.
enum class ImageStatus { kBuffered, kCaptioned, kTrained, kRejected };
const char* to_string(ImageStatus s) noexcept;
std::optional<ImageStatus> parse_image_status(std::string_view s) noexcept;
// As JSON: the same strings (so a status never turns into a number in an answer or a log).
NLOHMANN_JSON_SERIALIZE_ENUM(ImageStatus, {{ImageStatus::kBuffered, "buffered"},
                                           {ImageStatus::kCaptioned, "captioned"},
                                           {ImageStatus::kTrained, "trained"},
                                           {ImageStatus::kRejected, "rejected"}})

struct ImageRecord {
  std::int64_t id = 0;
  std::string sha256, mime;
  int width = 0, height = 0;
  std::int64_t bytes = 0;
  std::optional<std::string> robot_id;
  std::string origin;  // plan, upload, import
  ImageStatus status = ImageStatus::kBuffered;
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
std::pair<std::int64_t, bool> insert_image(Writer& w, const NewImage& img);
std::optional<ImageRecord> get_image(Reader& r, std::int64_t id);
std::optional<ImageRecord> find_image_by_sha(Reader& r, const std::string& sha256);
struct ImageFilter {
  std::optional<ImageStatus> status;
  std::optional<std::string> robot_id;
};
std::vector<ImageRecord> list_images(Reader& r, const ImageFilter& f, const Page& p);
bool delete_image(Writer& w, std::int64_t id);  // cascades to captions
void set_image_status(Writer& w, std::int64_t id, ImageStatus status);
std::int64_t count_images(Reader& r, std::optional<ImageStatus> status = std::nullopt);
// The most recent `limit` intake embeddings (for near-duplicate checks).
std::vector<std::vector<float>> recent_image_embeddings(Reader& r, int limit);
// Buffered images, oldest first, with no caption other than rejected ones (what the
// teacher has still to caption).
std::vector<std::int64_t> uncaptioned_images(Reader& r, int limit);

}  // namespace olivia::store
