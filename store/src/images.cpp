// Table `images`.
#include "olivia/store/images.hpp"

#include <array>

#include "sql.hpp"

namespace olivia::store {

namespace {

constexpr NameTable<ImageStatus, 4> kImageStatus{{{ImageStatus::kBuffered, "buffered"},
                                                  {ImageStatus::kCaptioned, "captioned"},
                                                  {ImageStatus::kTrained, "trained"},
                                                  {ImageStatus::kRejected, "rejected"}}};

const char* kImageCols =
    "id, sha256, mime, width, height, bytes, robot_id, origin, status, created_at";

ImageRecord image_from(const Statement& st) {
  ImageRecord r;
  r.id = st.col_int(0);
  r.sha256 = st.col_text(1);
  r.mime = st.col_text(2);
  r.width = static_cast<int>(st.col_int(3));
  r.height = static_cast<int>(st.col_int(4));
  r.bytes = st.col_int(5);
  r.robot_id = st.col_opt_text(6);
  r.origin = st.col_text(7);
  r.status = state_column(st, 8, kImageStatus, "images.status");
  r.created_at = st.col_text(9);
  return r;
}

}  // namespace

const char* to_string(ImageStatus s) noexcept {
  return name_in(kImageStatus, s);
}

std::optional<ImageStatus> parse_image_status(std::string_view s) noexcept {
  return parse_in(kImageStatus, s);
}

nlohmann::json ImageRecord::to_json() const {
  return {{"id", id},
          {"sha256", sha256},
          {"mime", mime},
          {"width", width},
          {"height", height},
          {"bytes", bytes},
          {"robot_id", robot_id ? nlohmann::json(*robot_id) : nlohmann::json()},
          {"origin", origin},
          {"status", to_string(status)},
          {"created_at", created_at}};
}

std::pair<std::int64_t, bool> insert_image(Writer& w, const NewImage& img) {
  if (auto existing = find_image_by_sha(w, img.sha256)) return {existing->id, false};
  Connection& c = sql(w);
  auto st = c.prepare(
      "INSERT INTO images(sha256, mime, width, height, bytes, robot_id, origin, embedding) "
      "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)");
  st.bind(1, img.sha256)
      .bind(2, img.mime)
      .bind(3, img.width)
      .bind(4, img.height)
      .bind(5, img.bytes);
  st.bind(6, img.robot_id).bind(7, img.origin);
  if (img.embedding.empty()) {
    st.bind_null(8);
  } else {
    auto blob = floats_to_blob(img.embedding);
    st.bind_blob(8, blob.data(), blob.size());
  }
  st.run();
  return {c.last_insert_rowid(), true};
}

std::optional<ImageRecord> get_image(Reader& r, std::int64_t id) {
  auto st = sql(r).prepare(std::string("SELECT ") + kImageCols + " FROM images WHERE id = ?1");
  st.bind(1, id);
  return first_row(st, image_from);
}

std::optional<ImageRecord> find_image_by_sha(Reader& r, const std::string& sha256) {
  auto st = sql(r).prepare(std::string("SELECT ") + kImageCols + " FROM images WHERE sha256 = ?1");
  st.bind(1, sha256);
  return first_row(st, image_from);
}

std::vector<ImageRecord> list_images(Reader& r, const ImageFilter& f, const Page& p) {
  auto st = sql(r).prepare(
      std::string("SELECT ") + kImageCols +
      " FROM images WHERE (?1 IS NULL OR status = ?1) AND (?2 IS NULL OR robot_id = ?2)"
      " AND id > ?3 ORDER BY id LIMIT ?4");
  st.bind(1, name_or_null(f.status));
  st.bind(2, f.robot_id);
  bind_page(st, 3, p);
  return all_rows(st, image_from);
}

bool delete_image(Writer& w, std::int64_t id) {
  Connection& c = sql(w);
  c.prepare("DELETE FROM images WHERE id = ?1").bind(1, id).run();
  return c.changes() > 0;
}

void set_image_status(Writer& w, std::int64_t id, ImageStatus status) {
  sql(w)
      .prepare("UPDATE images SET status = ?2 WHERE id = ?1")
      .bind(1, id)
      .bind(2, to_string(status))
      .run();
}

std::int64_t count_images(Reader& r, std::optional<ImageStatus> status) {
  auto st = sql(r).prepare("SELECT COUNT(*) FROM images WHERE (?1 IS NULL OR status = ?1)");
  st.bind(1, name_or_null(status));
  st.step();
  return st.col_int(0);
}

std::vector<std::vector<float>> recent_image_embeddings(Reader& r, int limit) {
  auto st = sql(r).prepare(
      "SELECT embedding FROM images WHERE embedding IS NOT NULL ORDER BY id DESC LIMIT ?1");
  st.bind(1, limit);
  std::vector<std::vector<float>> out;
  while (st.step()) out.push_back(blob_to_floats(st.col_blob(0)));
  return out;
}

std::vector<std::int64_t> uncaptioned_images(Reader& r, int limit) {
  auto st = sql(r).prepare(
      "SELECT id FROM images WHERE status = 'buffered' AND NOT EXISTS "
      "(SELECT 1 FROM captions WHERE image_id = images.id AND status != 'rejected') ORDER BY id "
      "LIMIT ?1");
  st.bind(1, limit);
  std::vector<std::int64_t> out;
  while (st.step()) out.push_back(st.col_int(0));
  return out;
}

}  // namespace olivia::store
