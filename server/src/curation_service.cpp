// CurationService: images, captions and their revisions, D_T's size, operator jobs.
#include "olivia/server/curation_service.hpp"

#include "inputs.hpp"
#include "olivia/model/pipeline.hpp"
#include "olivia/store/audit.hpp"

namespace olivia::server {

CurationService::CurationService(const ServerConfig& config, store::Database& db, const store::BlobStore& blobs,
                                 ModelService& models, JobService& jobs)
    : config_(config), db_(db), blobs_(blobs), models_(models), jobs_(jobs) {}

// ---- images ---------------------------------------------------------------------

CurationService::Upload CurationService::check_upload(std::string bytes, const std::string& name) const {
  const auto m = models_.current();
  auto u = decode_image_upload(std::move(bytes), name, config_, m ? m->image_size() : 0);
  Upload out;
  out.bytes = std::move(u.bytes);
  out.sha256 = std::move(u.sha256);
  out.mime = std::move(u.mime);
  out.width = u.width;
  out.height = u.height;
  if (m) {
    const auto e = with_field(name, [&] { return m->pipeline->embed_image(u.rgb); });
    out.embedding.assign(e.data(), e.data() + e.size());
  }
  return out;
}

std::pair<store::ImageRecord, bool> CurationService::store_upload(const Upload& u,
                                                                  const std::optional<std::string>& robot,
                                                                  const std::string& origin,
                                                                  const std::string& actor) {
  if (auto existing = db_.read([&](store::Reader& c) { return store::find_image_by_sha(c, u.sha256); })) {
    return {*existing, false};
  }
  store::NewImage ni = image_row(u, origin);
  ni.robot_id = robot;
  blobs_.put(u.sha256, u.bytes);  // durable before the row that names it
  return db_.write([&](store::Writer& c) {
    auto [id, created] = store::insert_image(c, ni);
    if (created) store::audit(c, actor, "image.create", "image:" + std::to_string(id), {{"sha256", u.sha256}});
    return std::make_pair(*store::get_image(c, id), created);
  });
}

std::vector<store::ImageRecord> CurationService::list_images(const store::ImageFilter& f, const store::Page& p) const {
  return db_.read([&](store::Reader& c) { return store::list_images(c, f, p); });
}

store::ImageRecord CurationService::image(std::int64_t id) const {
  auto img = db_.read([&](store::Reader& c) { return store::get_image(c, id); });
  if (!img) throw Error(ErrorKind::kNotFound, "image " + std::to_string(id) + " does not exist");
  return *img;
}

std::pair<store::ImageRecord, std::vector<store::CaptionRecord>> CurationService::image_with_captions(
    std::int64_t id) const {
  auto [img, caps] = db_.read([&](store::Reader& c) {
    auto i = store::get_image(c, id);
    store::CaptionFilter f;
    f.image_id = id;
    return std::make_pair(i, i ? store::list_captions(c, f, {1000, std::nullopt}) : std::vector<store::CaptionRecord>{});
  });
  if (!img) throw Error(ErrorKind::kNotFound, "image " + std::to_string(id) + " does not exist");
  return {*img, std::move(caps)};
}

std::string CurationService::image_bytes(const store::ImageRecord& img) const {
  try {
    return blobs_.get(img.sha256);
  } catch (const Error&) {
    throw Error(ErrorKind::kNotFound, "image " + std::to_string(img.id) + ": its bytes are missing");
  }
}

void CurationService::delete_image(std::int64_t id, const std::string& actor) {
  std::vector<std::int64_t> caption_ids;
  std::string sha;
  db_.write([&](store::Writer& c) {
    auto img = store::get_image(c, id);
    if (!img) throw Error(ErrorKind::kNotFound, "image " + std::to_string(id) + " does not exist");
    sha = img->sha256;
    store::CaptionFilter f;
    f.image_id = id;
    for (const auto& cap : store::list_captions(c, f, {100000, std::nullopt})) caption_ids.push_back(cap.id);
    store::delete_image(c, id);
    store::audit(c, actor, "image.delete", "image:" + std::to_string(id), {{"sha256", sha}, {"captions", caption_ids}});
  });
  blobs_.remove(sha);
  captions_changed(caption_ids);
}

// ---- captions -------------------------------------------------------------------

store::CaptionRecord CurationService::add_caption(std::int64_t image_id, const NewCaption& in,
                                                  const std::string& actor) {
  auto rec = db_.write([&](store::Writer& c) {
    if (!store::get_image(c, image_id))
      throw Error(ErrorKind::kNotFound, "image " + std::to_string(image_id) + " does not exist");
    auto r = store::insert_caption(c, image_id, in.long_text, in.short_text, in.source, in.status, actor);
    store::audit(c, actor, "caption.create", "caption:" + std::to_string(r.id),
                 {{"image_id", image_id}, {"status", r.status}, {"source", r.source}});
    return r;
  });
  captions_changed({rec.id});
  return rec;
}

std::pair<store::CaptionRecord, bool> CurationService::import_caption(std::optional<std::int64_t> image_id,
                                                                      const std::string& sha, const NewCaption& cap,
                                                                      const std::string& actor,
                                                                      const std::string& prefix) {
  return db_.write([&](store::Writer& c) {
    std::optional<store::ImageRecord> img = image_id ? store::get_image(c, *image_id) : store::find_image_by_sha(c, sha);
    if (!img)
      throw Error(ErrorKind::kNotFound,
                  prefix + "image " + (image_id ? std::to_string(*image_id) : sha) + " does not exist");
    if (auto existing = store::find_caption(c, img->id, cap.long_text, cap.short_text, cap.source)) {
      return std::make_pair(*existing, false);
    }
    auto rc = store::insert_caption(c, img->id, cap.long_text, cap.short_text, cap.source, cap.status, actor);
    store::audit(c, actor, "caption.import", "caption:" + std::to_string(rc.id),
                 {{"image_id", img->id}, {"status", rc.status}, {"source", rc.source}});
    return std::make_pair(rc, true);
  });
}

void CurationService::captions_changed(const std::vector<std::int64_t>& caption_ids) {
  if (caption_ids.empty()) return;
  models_.update_bank(caption_ids);
  jobs_.maybe_queue_llu("auto");
}

std::vector<store::CaptionRecord> CurationService::list_captions(const store::CaptionFilter& f,
                                                                 const store::Page& p) const {
  return db_.read([&](store::Reader& c) { return store::list_captions(c, f, p); });
}

std::string CurationService::export_captions(const store::CaptionFilter& f) const {
  std::string out;
  db_.read([&](store::Reader& c) {
    store::Page p{1000, std::nullopt};
    for (;;) {
      auto items = store::list_captions(c, f, p);
      for (const auto& cap : items) {
        auto j = cap.to_json();
        if (auto img = store::get_image(c, cap.image_id)) j["image_sha256"] = img->sha256;
        j["revisions"] = store::caption_revisions(c, cap.id).size();
        out += j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
      }
      if (static_cast<int>(items.size()) < p.limit) break;
      p.cursor = items.back().id;
    }
  });
  return out;
}

std::pair<store::CaptionRecord, std::vector<store::CaptionRevision>> CurationService::caption_with_revisions(
    std::int64_t id) const {
  auto [cap, revs] = db_.read([&](store::Reader& c) {
    return std::make_pair(store::get_caption(c, id), store::caption_revisions(c, id));
  });
  if (!cap) throw Error(ErrorKind::kNotFound, "caption " + std::to_string(id) + " does not exist");
  return {*cap, std::move(revs)};
}

void CurationService::edit_caption(std::int64_t id, const store::CaptionEdit& e, const std::string& actor) {
  db_.write([&](store::Writer& c) {
    auto before = store::get_caption(c, id);
    if (!before) throw Error(ErrorKind::kNotFound, "caption " + std::to_string(id) + " does not exist");
    auto after = store::update_caption(c, id, e, actor);
    std::string action = "caption.edit";
    if (after.status != before->status) {
      action = after.status == store::CaptionStatus::kAccepted   ? "caption.accept"
               : after.status == store::CaptionStatus::kRejected ? "caption.reject"
                                                                 : "caption.reopen";
    }
    store::audit(c, actor, action, "caption:" + std::to_string(id),
                 {{"revision", after.revision}, {"from", before->status}, {"to", after.status}});
  });
  captions_changed({id});
}

CurationService::BankInfo CurationService::bank() const {
  const auto m = models_.serving();
  BankInfo b;
  b.model_version = m->version;
  b.size = m->bank->size();
  for (std::size_t i = 0; i < m->bank->size(); ++i) b.seeds += m->bank->meta(i).caption_id ? 0 : 1;
  b.dim = m->embed_dim();
  return b;
}

}  // namespace olivia::server
