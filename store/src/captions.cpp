// Tables `captions` and `caption_revisions`.
#include "olivia/store/captions.hpp"

#include <array>

#include "sql.hpp"

namespace olivia::store {

namespace {

constexpr NameTable<CaptionStatus, 3> kCaptionStatus{{{CaptionStatus::kPending, "pending"},
                                                      {CaptionStatus::kAccepted, "accepted"},
                                                      {CaptionStatus::kRejected, "rejected"}}};

const char* kCaptionCols =
    "id, image_id, long_text, short_text, source, status, reviewer, revision, created_at, "
    "updated_at";

CaptionRecord caption_from(const Statement& st) {
  CaptionRecord r;
  r.id = st.col_int(0);
  r.image_id = st.col_int(1);
  r.long_text = st.col_text(2);
  r.short_text = st.col_text(3);
  r.source = st.col_text(4);
  r.status = state_column(st, 5, kCaptionStatus, "captions.status");
  r.reviewer = st.col_opt_text(6);
  r.revision = static_cast<int>(st.col_int(7));
  r.created_at = st.col_text(8);
  r.updated_at = st.col_text(9);
  return r;
}

void insert_revision(Connection& c, std::int64_t id, const CaptionRecord& r,
                     const std::string& editor) {
  c.prepare(
       "INSERT INTO caption_revisions(caption_id, revision, long_text, short_text, status, editor) "
       "VALUES (?1, ?2, ?3, ?4, ?5, ?6)")
      .bind(1, id)
      .bind(2, r.revision)
      .bind(3, r.long_text)
      .bind(4, r.short_text)
      .bind(5, to_string(r.status))
      .bind(6, editor)
      .run();
}

// The newest accepted caption of each image: the pairs fine-tuning learns from.
constexpr const char* kPairsSelect =
    "SELECT i.id, c.id, i.sha256, c.long_text, c.short_text FROM images i "
    "JOIN captions c ON c.id = (SELECT MAX(id) FROM captions WHERE image_id = i.id AND status = "
    "'accepted') ";

std::vector<TrainingPair> pairs_from(Statement& st) {
  std::vector<TrainingPair> out;
  while (st.step())
    out.push_back({st.col_int(0), st.col_int(1), st.col_text(2), st.col_text(3), st.col_text(4)});
  return out;
}

}  // namespace

const char* to_string(CaptionStatus s) noexcept {
  return name_in(kCaptionStatus, s);
}

std::optional<CaptionStatus> parse_caption_status(std::string_view s) noexcept {
  return parse_in(kCaptionStatus, s);
}

nlohmann::json CaptionRecord::to_json() const {
  return {{"id", id},
          {"image_id", image_id},
          {"long", long_text},
          {"short", short_text},
          {"source", source},
          {"status", to_string(status)},
          {"reviewer", reviewer ? nlohmann::json(*reviewer) : nlohmann::json()},
          {"revision", revision},
          {"created_at", created_at},
          {"updated_at", updated_at}};
}

void refresh_image_status(Writer& w, std::int64_t image_id) {
  auto img = get_image(w, image_id);
  if (!img || img->status == ImageStatus::kTrained || img->status == ImageStatus::kRejected) return;
  auto st =
      sql(w).prepare("SELECT COUNT(*) FROM captions WHERE image_id = ?1 AND status = 'accepted'");
  st.bind(1, image_id);
  st.step();
  const ImageStatus want = st.col_int(0) > 0 ? ImageStatus::kCaptioned : ImageStatus::kBuffered;
  if (want != img->status) set_image_status(w, image_id, want);
}

CaptionRecord insert_caption(Writer& w, std::int64_t image_id, const std::string& long_text,
                             const std::string& short_text, const std::string& source,
                             CaptionStatus status, const std::string& editor) {
  if (!get_image(w, image_id)) {
    throw StoreError(ErrorKind::kNotFound, "image " + std::to_string(image_id) + " does not exist");
  }
  Connection& c = sql(w);
  auto st = c.prepare(
      "INSERT INTO captions(image_id, long_text, short_text, source, status, reviewer) "
      "VALUES (?1, ?2, ?3, ?4, ?5, ?6)");
  st.bind(1, image_id)
      .bind(2, long_text)
      .bind(3, short_text)
      .bind(4, source)
      .bind(5, to_string(status));
  st.bind(6, status == CaptionStatus::kPending ? std::optional<std::string>()
                                               : std::optional<std::string>(editor));
  st.run();
  const std::int64_t id = c.last_insert_rowid();
  CaptionRecord first;
  first.revision = 1;
  first.long_text = long_text;
  first.short_text = short_text;
  first.status = status;
  insert_revision(c, id, first, editor);
  refresh_image_status(w, image_id);
  return *get_caption(w, id);
}

std::optional<CaptionRecord> find_caption(Reader& r, std::int64_t image_id,
                                          const std::string& long_text,
                                          const std::string& short_text,
                                          const std::string& source) {
  auto st = sql(r).prepare(
      std::string("SELECT ") + kCaptionCols +
      " FROM captions WHERE image_id = ?1 AND long_text = ?2 AND short_text = ?3 AND source = ?4"
      " ORDER BY id LIMIT 1");
  st.bind(1, image_id).bind(2, long_text).bind(3, short_text).bind(4, source);
  return first_row(st, caption_from);
}

bool has_live_caption_from(Reader& r, std::int64_t image_id, const std::string& source) {
  auto st = sql(r).prepare(
      "SELECT 1 FROM captions WHERE image_id = ?1 AND source = ?2 AND status != 'rejected' LIMIT "
      "1");
  st.bind(1, image_id).bind(2, source);
  return st.step();
}

std::optional<CaptionRecord> get_caption(Reader& r, std::int64_t id) {
  auto st = sql(r).prepare(std::string("SELECT ") + kCaptionCols + " FROM captions WHERE id = ?1");
  st.bind(1, id);
  return first_row(st, caption_from);
}

std::vector<CaptionRevision> caption_revisions(Reader& r, std::int64_t id) {
  auto st = sql(r).prepare(
      "SELECT revision, long_text, short_text, status, editor, at FROM caption_revisions "
      "WHERE caption_id = ?1 ORDER BY revision");
  st.bind(1, id);
  std::vector<CaptionRevision> out;
  while (st.step()) {
    out.push_back({static_cast<int>(st.col_int(0)), st.col_text(1), st.col_text(2),
                   state_column(st, 3, kCaptionStatus, "captions.status"), st.col_text(4),
                   st.col_text(5)});
  }
  return out;
}

CaptionRecord update_caption(Writer& w, std::int64_t id, const CaptionEdit& edit,
                             const std::string& editor) {
  auto cur = get_caption(w, id);
  if (!cur)
    throw StoreError(ErrorKind::kNotFound, "caption " + std::to_string(id) + " does not exist");
  CaptionRecord next = *cur;
  if (edit.long_text) next.long_text = *edit.long_text;
  if (edit.short_text) next.short_text = *edit.short_text;
  if (edit.status) next.status = *edit.status;
  next.revision = cur->revision + 1;
  Connection& c = sql(w);
  c.prepare(
       "UPDATE captions SET long_text = ?2, short_text = ?3, status = ?4, reviewer = ?5, revision "
       "= ?6, "
       "updated_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now') WHERE id = ?1")
      .bind(1, id)
      .bind(2, next.long_text)
      .bind(3, next.short_text)
      .bind(4, to_string(next.status))
      .bind(5, editor)
      .bind(6, next.revision)
      .run();
  insert_revision(c, id, next, editor);
  refresh_image_status(w, cur->image_id);
  return *get_caption(w, id);
}

std::vector<CaptionRecord> list_captions(Reader& r, const CaptionFilter& f, const Page& p) {
  auto st = sql(r).prepare(
      std::string("SELECT ") + kCaptionCols +
      " FROM captions WHERE (?1 IS NULL OR status = ?1) AND (?2 IS NULL OR source = ?2)"
      " AND (?3 IS NULL OR image_id = ?3) AND id > ?4 ORDER BY id LIMIT ?5");
  st.bind(1, name_or_null(f.status));
  st.bind(2, f.source).bind(3, f.image_id);
  bind_page(st, 4, p);
  return all_rows(st, caption_from);
}

std::vector<TrainingPair> captioned_batch(Reader& r, int limit) {
  auto st = sql(r).prepare(std::string(kPairsSelect) +
                           "WHERE i.status = 'captioned' ORDER BY i.id LIMIT ?1");
  st.bind(1, limit);
  return pairs_from(st);
}

std::vector<TrainingPair> training_pairs_with_status(Reader& r,
                                                     const std::vector<ImageStatus>& statuses) {
  std::string in;
  for (std::size_t i = 0; i < statuses.size(); ++i) in += (i ? ", ?" : "?") + std::to_string(i + 1);
  if (in.empty()) return {};
  auto st =
      sql(r).prepare(std::string(kPairsSelect) + "WHERE i.status IN (" + in + ") ORDER BY i.id");
  for (std::size_t i = 0; i < statuses.size(); ++i)
    st.bind(static_cast<int>(i) + 1, to_string(statuses[i]));
  return pairs_from(st);
}

std::vector<TrainingPair> training_pairs_for(Reader& r,
                                             const std::vector<std::int64_t>& image_ids) {
  std::vector<TrainingPair> out;
  auto st = sql(r).prepare(std::string(kPairsSelect) + "WHERE i.id = ?1");
  for (auto id : image_ids) {
    st.reset();
    st.bind(1, id);
    auto one = pairs_from(st);
    out.insert(out.end(), one.begin(), one.end());
  }
  return out;
}

std::vector<AcceptedCaption> accepted_captions(Reader& r) {
  auto st =
      sql(r).prepare("SELECT id, long_text FROM captions WHERE status = 'accepted' ORDER BY id");
  std::vector<AcceptedCaption> out;
  while (st.step()) out.push_back({st.col_int(0), st.col_text(1)});
  return out;
}

}  // namespace olivia::store
