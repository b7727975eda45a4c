// Images, captions with revisions, and the audit log.
#include "olivia/store/records.hpp"

namespace olivia::store {

namespace {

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
  r.status = st.col_text(8);
  r.created_at = st.col_text(9);
  return r;
}

const char* kCaptionCols =
    "id, image_id, long_text, short_text, source, status, reviewer, revision, created_at, updated_at";

CaptionRecord caption_from(const Statement& st) {
  CaptionRecord r;
  r.id = st.col_int(0);
  r.image_id = st.col_int(1);
  r.long_text = st.col_text(2);
  r.short_text = st.col_text(3);
  r.source = st.col_text(4);
  r.status = st.col_text(5);
  r.reviewer = st.col_opt_text(6);
  r.revision = static_cast<int>(st.col_int(7));
  r.created_at = st.col_text(8);
  r.updated_at = st.col_text(9);
  return r;
}

bool valid_caption_status(const std::string& s) {
  return s == "pending" || s == "accepted" || s == "rejected";
}

}  // namespace

nlohmann::json ImageRecord::to_json() const {
  return {{"id", id},         {"sha256", sha256}, {"mime", mime},     {"width", width},
          {"height", height}, {"bytes", bytes},   {"robot_id", robot_id ? nlohmann::json(*robot_id) : nlohmann::json()},
          {"origin", origin}, {"status", status}, {"created_at", created_at}};
}

nlohmann::json CaptionRecord::to_json() const {
  return {{"id", id},
          {"image_id", image_id},
          {"long", long_text},
          {"short", short_text},
          {"source", source},
          {"status", status},
          {"reviewer", reviewer ? nlohmann::json(*reviewer) : nlohmann::json()},
          {"revision", revision},
          {"created_at", created_at},
          {"updated_at", updated_at}};
}

std::pair<std::int64_t, bool> insert_image(Connection& c, const NewImage& img) {
  if (auto existing = find_image_by_sha(c, img.sha256)) return {existing->id, false};
  auto st = c.prepare(
      "INSERT INTO images(sha256, mime, width, height, bytes, robot_id, origin, embedding) "
      "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)");
  st.bind(1, img.sha256).bind(2, img.mime).bind(3, img.width).bind(4, img.height).bind(5, img.bytes);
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

std::optional<ImageRecord> get_image(Connection& c, std::int64_t id) {
  auto st = c.prepare(std::string("SELECT ") + kImageCols + " FROM images WHERE id = ?1");
  st.bind(1, id);
  if (!st.step()) return std::nullopt;
  return image_from(st);
}

std::optional<ImageRecord> find_image_by_sha(Connection& c, const std::string& sha256) {
  auto st = c.prepare(std::string("SELECT ") + kImageCols + " FROM images WHERE sha256 = ?1");
  st.bind(1, sha256);
  if (!st.step()) return std::nullopt;
  return image_from(st);
}

std::vector<ImageRecord> list_images(Connection& c, const ImageFilter& f, const Page& p) {
  auto st = c.prepare(std::string("SELECT ") + kImageCols +
                      " FROM images WHERE (?1 IS NULL OR status = ?1) AND (?2 IS NULL OR robot_id = ?2)"
                      " AND id > ?3 ORDER BY id LIMIT ?4");
  st.bind(1, f.status).bind(2, f.robot_id).bind(3, p.cursor.value_or(0)).bind(4, p.limit);
  std::vector<ImageRecord> out;
  while (st.step()) out.push_back(image_from(st));
  return out;
}

bool delete_image(Connection& c, std::int64_t id) {
  c.prepare("DELETE FROM images WHERE id = ?1").bind(1, id).run();
  return c.changes() > 0;
}

void set_image_status(Connection& c, std::int64_t id, const std::string& status) {
  c.prepare("UPDATE images SET status = ?2 WHERE id = ?1").bind(1, id).bind(2, status).run();
}

std::int64_t count_images(Connection& c, const std::optional<std::string>& status) {
  auto st = c.prepare("SELECT COUNT(*) FROM images WHERE (?1 IS NULL OR status = ?1)");
  st.bind(1, status);
  st.step();
  return st.col_int(0);
}

std::vector<std::vector<float>> recent_image_embeddings(Connection& c, int limit) {
  auto st = c.prepare("SELECT embedding FROM images WHERE embedding IS NOT NULL ORDER BY id DESC LIMIT ?1");
  st.bind(1, limit);
  std::vector<std::vector<float>> out;
  while (st.step()) out.push_back(blob_to_floats(st.col_blob(0)));
  return out;
}

// ---- captions -------------------------------------------------------------------

void refresh_image_status(Connection& c, std::int64_t image_id) {
  auto img = get_image(c, image_id);
  if (!img || img->status == "trained" || img->status == "rejected") return;
  auto st = c.prepare("SELECT COUNT(*) FROM captions WHERE image_id = ?1 AND status = 'accepted'");
  st.bind(1, image_id);
  st.step();
  const std::string want = st.col_int(0) > 0 ? "captioned" : "buffered";
  if (want != img->status) set_image_status(c, image_id, want);
}

CaptionRecord insert_caption(Connection& c, std::int64_t image_id, const std::string& long_text,
                             const std::string& short_text, const std::string& source, const std::string& status,
                             const std::string& editor) {
  if (!valid_caption_status(status)) throw StoreError(ErrorKind::kInvalidArgument, "status: '" + status + "'");
  if (!get_image(c, image_id)) {
    throw StoreError(ErrorKind::kNotFound, "image " + std::to_string(image_id) + " does not exist");
  }
  auto st = c.prepare(
      "INSERT INTO captions(image_id, long_text, short_text, source, status, reviewer) "
      "VALUES (?1, ?2, ?3, ?4, ?5, ?6)");
  st.bind(1, image_id).bind(2, long_text).bind(3, short_text).bind(4, source).bind(5, status);
  st.bind(6, status == "pending" ? std::optional<std::string>() : std::optional<std::string>(editor));
  st.run();
  const std::int64_t id = c.last_insert_rowid();
  c.prepare(
       "INSERT INTO caption_revisions(caption_id, revision, long_text, short_text, status, editor) "
       "VALUES (?1, 1, ?2, ?3, ?4, ?5)")
      .bind(1, id)
      .bind(2, long_text)
      .bind(3, short_text)
      .bind(4, status)
      .bind(5, editor)
      .run();
  refresh_image_status(c, image_id);
  return *get_caption(c, id);
}

std::optional<CaptionRecord> find_caption(Connection& c, std::int64_t image_id, const std::string& long_text,
                                          const std::string& short_text, const std::string& source) {
  auto st = c.prepare(std::string("SELECT ") + kCaptionCols +
                      " FROM captions WHERE image_id = ?1 AND long_text = ?2 AND short_text = ?3 AND source = ?4"
                      " ORDER BY id LIMIT 1");
  st.bind(1, image_id).bind(2, long_text).bind(3, short_text).bind(4, source);
  if (!st.step()) return std::nullopt;
  return caption_from(st);
}

std::optional<CaptionRecord> get_caption(Connection& c, std::int64_t id) {
  auto st = c.prepare(std::string("SELECT ") + kCaptionCols + " FROM captions WHERE id = ?1");
  st.bind(1, id);
  if (!st.step()) return std::nullopt;
  return caption_from(st);
}

std::vector<CaptionRevision> caption_revisions(Connection& c, std::int64_t id) {
  auto st = c.prepare(
      "SELECT revision, long_text, short_text, status, editor, at FROM caption_revisions "
      "WHERE caption_id = ?1 ORDER BY revision");
  st.bind(1, id);
  std::vector<CaptionRevision> out;
  while (st.step()) {
    out.push_back({static_cast<int>(st.col_int(0)), st.col_text(1), st.col_text(2), st.col_text(3),
                   st.col_text(4), st.col_text(5)});
  }
  return out;
}

CaptionRecord update_caption(Connection& c, std::int64_t id, const CaptionEdit& edit, const std::string& editor) {
  auto cur = get_caption(c, id);
  if (!cur) throw StoreError(ErrorKind::kNotFound, "caption " + std::to_string(id) + " does not exist");
  if (edit.status && !valid_caption_status(*edit.status)) {
    throw StoreError(ErrorKind::kInvalidArgument, "status: '" + *edit.status + "' is not pending, accepted or rejected");
  }
  CaptionRecord next = *cur;
  if (edit.long_text) next.long_text = *edit.long_text;
  if (edit.short_text) next.short_text = *edit.short_text;
  if (edit.status) next.status = *edit.status;
  next.revision = cur->revision + 1;
  c.prepare(
       "UPDATE captions SET long_text = ?2, short_text = ?3, status = ?4, reviewer = ?5, revision = ?6, "
       "updated_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now') WHERE id = ?1")
      .bind(1, id)
      .bind(2, next.long_text)
      .bind(3, next.short_text)
      .bind(4, next.status)
      .bind(5, editor)
      .bind(6, next.revision)
      .run();
  c.prepare(
       "INSERT INTO caption_revisions(caption_id, revision, long_text, short_text, status, editor) "
       "VALUES (?1, ?2, ?3, ?4, ?5, ?6)")
      .bind(1, id)
      .bind(2, next.revision)
      .bind(3, next.long_text)
      .bind(4, next.short_text)
      .bind(5, next.status)
      .bind(6, editor)
      .run();
  refresh_image_status(c, cur->image_id);
  return *get_caption(c, id);
}

std::vector<CaptionRecord> list_captions(Connection& c, const CaptionFilter& f, const Page& p) {
  auto st = c.prepare(std::string("SELECT ") + kCaptionCols +
                      " FROM captions WHERE (?1 IS NULL OR status = ?1) AND (?2 IS NULL OR source = ?2)"
                      " AND (?3 IS NULL OR image_id = ?3) AND id > ?4 ORDER BY id LIMIT ?5");
  st.bind(1, f.status).bind(2, f.source).bind(3, f.image_id).bind(4, p.cursor.value_or(0)).bind(5, p.limit);
  std::vector<CaptionRecord> out;
  while (st.step()) out.push_back(caption_from(st));
  return out;
}

namespace {
std::vector<TrainingPair> pairs_from(Statement& st) {
  std::vector<TrainingPair> out;
  while (st.step()) {
    out.push_back({st.col_int(0), st.col_int(1), st.col_text(2), st.col_text(3), st.col_text(4)});
  }
  return out;
}
}  // namespace

std::vector<TrainingPair> captioned_batch(Connection& c, int limit) {
  auto st = c.prepare(
      "SELECT i.id, c.id, i.sha256, c.long_text, c.short_text FROM images i "
      "JOIN captions c ON c.id = (SELECT MAX(id) FROM captions WHERE image_id = i.id AND status = 'accepted') "
      "WHERE i.status = 'captioned' ORDER BY i.id LIMIT ?1");
  st.bind(1, limit);
  return pairs_from(st);
}

std::vector<TrainingPair> training_pairs_for(Connection& c, const std::vector<std::int64_t>& image_ids) {
  std::vector<TrainingPair> out;
  auto st = c.prepare(
      "SELECT i.id, c.id, i.sha256, c.long_text, c.short_text FROM images i "
      "JOIN captions c ON c.id = (SELECT MAX(id) FROM captions WHERE image_id = i.id AND status = 'accepted') "
      "WHERE i.id = ?1");
  for (auto id : image_ids) {
    st.reset();
    st.bind(1, id);
    auto one = pairs_from(st);
    out.insert(out.end(), one.begin(), one.end());
  }
  return out;
}

std::vector<AcceptedCaption> accepted_captions(Connection& c) {
  auto st = c.prepare("SELECT id, long_text FROM captions WHERE status = 'accepted' ORDER BY id");
  std::vector<AcceptedCaption> out;
  while (st.step()) out.push_back({st.col_int(0), st.col_text(1)});
  return out;
}

// ---- audit ----------------------------------------------------------------------

void audit(Connection& c, const std::string& actor, const std::string& action, const std::string& subject,
           const nlohmann::json& detail) {
  c.prepare("INSERT INTO audit_log(actor, action, subject, detail) VALUES (?1, ?2, ?3, ?4)")
      .bind(1, actor)
      .bind(2, action)
      .bind(3, subject)
      .bind(4, detail.dump())
      .run();
}

std::vector<AuditEntry> list_audit(Connection& c, const Page& p) {
  auto st = c.prepare(
      "SELECT id, at, actor, action, subject, detail FROM audit_log WHERE id > ?1 ORDER BY id LIMIT ?2");
  st.bind(1, p.cursor.value_or(0)).bind(2, p.limit);
  std::vector<AuditEntry> out;
  while (st.step()) {
    out.push_back({st.col_int(0), st.col_text(1), st.col_text(2), st.col_text(3), st.col_text(4),
                   nlohmann::json::parse(st.col_text(5), nullptr, false)});
  }
  return out;
}

}  // namespace olivia::store
