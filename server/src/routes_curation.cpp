// Curation (operator role): images of the LLU buffer and uploads, captions with
// revisions, JSONL import/export, the teacher, and the text bank D_T.
#include <algorithm>
#include <sstream>

#include "inputs.hpp"
#include "olivia/model/pipeline.hpp"
#include "routes.hpp"

namespace olivia::server {

namespace {

constexpr std::size_t kMaxLong = 8192, kMaxShort = 2048, kMaxSource = 128;

std::optional<std::string> query_enum(const Request& req, const char* name, std::initializer_list<const char*> allowed) {
  auto v = req.query_param(name);
  if (!v || v->empty()) return std::nullopt;
  for (const char* a : allowed) {
    if (*v == a) return v;
  }
  std::string list;
  for (const char* a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
  bad_request(std::string(name) + ": '" + v->substr(0, 40) + "' is not one of " + list);
}

store::ImageRecord image_or_404(App& app, std::int64_t id) {
  auto img = app.db().read([&](store::Reader& c) { return store::get_image(c, id); });
  if (!img) throw HttpError(ErrorKind::kNotFound, "image " + std::to_string(id) + " does not exist");
  return *img;
}

// A validated upload without its pixels: what storing it needs (the decoded frame is
// dropped as soon as it is embedded, so a batch never holds more than one).
struct CheckedUpload {
  std::string bytes, sha256, mime;
  int width = 0, height = 0;
  std::vector<float> embedding;  // empty when no model is loaded
};

CheckedUpload check_upload(App& app, std::string bytes, const std::string& name) {
  const auto m = app.model().get();
  auto u = decode_image_upload(std::move(bytes), name, app.config(), m ? m->image_size() : 0);
  CheckedUpload out{std::move(u.bytes), std::move(u.sha256), std::move(u.mime), u.width, u.height, {}};
  if (m) {
    const auto e = with_field(name, [&] { return m->pipeline->embed_image(u.rgb); });
    out.embedding.assign(e.data(), e.data() + e.size());
  }
  return out;
}

// Stores one checked upload; returns (record, created).
std::pair<store::ImageRecord, bool> store_upload(App& app, const CheckedUpload& u,
                                                 const std::optional<std::string>& robot, const std::string& origin,
                                                 const std::string& actor) {
  if (auto existing = app.db().read([&](store::Reader& c) { return store::find_image_by_sha(c, u.sha256); })) {
    return {*existing, false};
  }
  store::NewImage ni;
  ni.sha256 = u.sha256;
  ni.mime = u.mime;
  ni.width = u.width;
  ni.height = u.height;
  ni.bytes = static_cast<std::int64_t>(u.bytes.size());
  ni.robot_id = robot;
  ni.origin = origin;
  ni.embedding = u.embedding;
  app.blobs().put(u.sha256, u.bytes);  // durable before the row that names it
  return app.db().write([&](store::Writer& c) {
    auto [id, created] = store::insert_image(c, ni);
    if (created) store::audit(c, actor, "image.create", "image:" + std::to_string(id), {{"sha256", u.sha256}});
    return std::make_pair(*store::get_image(c, id), created);
  });
}

Response list_images(App& app, Request& req) {
  store::ImageFilter f;
  if (auto s = query_enum(req, "status", {"buffered", "captioned", "trained", "rejected"})) {
    f.status = store::parse_image_status(*s);
  }
  if (auto r = req.query_param("robot_id"); r && !r->empty()) f.robot_id = *r;
  const auto p = page_from(req, app.config().max_list_limit);
  auto items = app.db().read([&](store::Reader& c) { return store::list_images(c, f, one_more(p)); });
  return Response::json(page_json("images", items, p));
}

Response upload_images(App& app, Request& req) {
  std::vector<std::pair<std::string, std::string>> blobs;  // (field name, bytes)
  std::optional<std::string> robot;
  if (req.is_multipart()) {
    int i = 0;
    for (const auto& p : req.parts) {
      if (p.name == "robot_id") {
        robot = p.content.substr(0, 128);
      } else if (p.name == "image" || p.name == "images" || !p.filename.empty()) {
        blobs.emplace_back("images[" + std::to_string(i++) + "]", p.content);
      }
    }
  } else {
    const auto j = json_body(req);
    if (field(j, "robot_id")) robot = str_field(j, "robot_id", "robot_id", false, 128);
    if (const auto* one = field(j, "image")) {
      if (!one->is_string()) bad_request("image: expected a base64 string");
      blobs.emplace_back("image", base64_decode(one->get<std::string>(), "image"));
    } else if (const auto* arr = field(j, "images")) {
      if (!arr->is_array()) bad_request("images: expected an array of base64 strings");
      for (std::size_t i = 0; i < arr->size(); ++i) {
        const auto name = "images[" + std::to_string(i) + "]";
        if (!(*arr)[i].is_string()) bad_request(name + ": expected a base64 string");
        blobs.emplace_back(name, base64_decode((*arr)[i].get<std::string>(), name));
      }
    }
  }
  if (blobs.empty()) bad_request("images: missing (give \"image\", \"images\" or multipart parts)");
  if (blobs.size() > static_cast<std::size_t>(app.config().max_batch)) {
    throw HttpError(ErrorKind::kTooLarge, "images: more than --max-batch " + std::to_string(app.config().max_batch));
  }
  // Validate every image before storing any; each decoded frame is embedded and
  // dropped before the next is decoded.
  std::vector<CheckedUpload> ups;
  for (auto& [name, bytes] : blobs) ups.push_back(check_upload(app, std::move(bytes), name));
  nlohmann::json out = nlohmann::json::array();
  bool any_created = false;
  for (auto& u : ups) {
    auto [rec, created] = store_upload(app, u, robot, "upload", req.actor);
    any_created = any_created || created;
    auto j = rec.to_json();
    j["created"] = created;
    out.push_back(j);
  }
  return Response::json({{"images", out}}, any_created ? 201 : 200);
}

Response get_image(App& app, Request& req) {
  const auto id = id_param(req);
  auto [img, caps] = app.db().read([&](store::Reader& c) {
    auto i = store::get_image(c, id);
    store::CaptionFilter f;
    f.image_id = id;
    return std::make_pair(i, i ? store::list_captions(c, f, {1000, std::nullopt}) : std::vector<store::CaptionRecord>{});
  });
  if (!img) throw HttpError(ErrorKind::kNotFound, "image " + std::to_string(id) + " does not exist");
  auto j = img->to_json();
  j["captions"] = nlohmann::json::array();
  for (const auto& c : caps) j["captions"].push_back(c.to_json());
  return Response::json(j);
}

Response image_content(App& app, Request& req) {
  const auto img = image_or_404(app, id_param(req));
  std::string bytes;
  try {
    bytes = app.blobs().get(img.sha256);
  } catch (const Error&) {
    throw HttpError(ErrorKind::kNotFound, "image " + std::to_string(img.id) + ": its bytes are missing");
  }
  auto r = Response::text(std::move(bytes), img.mime);
  r.headers.emplace_back("Cache-Control", "private, max-age=86400, immutable");
  return r;
}

Response delete_image(App& app, Request& req) {
  const auto id = id_param(req);
  std::vector<std::int64_t> caption_ids;
  std::string sha;
  app.db().write([&](store::Writer& c) {
    auto img = store::get_image(c, id);
    if (!img) throw HttpError(ErrorKind::kNotFound, "image " + std::to_string(id) + " does not exist");
    sha = img->sha256;
    store::CaptionFilter f;
    f.image_id = id;
    for (const auto& cap : store::list_captions(c, f, {100000, std::nullopt})) caption_ids.push_back(cap.id);
    store::delete_image(c, id);
    store::audit(c, req.actor, "image.delete", "image:" + std::to_string(id), {{"sha256", sha}, {"captions", caption_ids}});
  });
  app.blobs().remove(sha);
  for (auto cid : caption_ids) app.caption_changed(cid);
  return Response::json({{"deleted", id}});
}

struct CaptionInput {
  std::string long_text, short_text, source;
  store::CaptionStatus status = store::CaptionStatus::kPending;
};

// `tokens`: the daemon requires tokens, so the caller has an identity. Then
// "operator:NAME" must name the caller's own token (nobody captions in another's name);
// "teacher:MODEL" stays allowed (captions from an offline teacher run), with the
// uploader kept in created_by and the audit log. Open (loopback development) daemons
// have no identities to check.
CaptionInput caption_input(const nlohmann::json& j, const std::string& actor, bool tokens, const std::string& prefix) {
  CaptionInput in;
  in.long_text = str_field(j, "long", prefix + "long", true, kMaxLong);
  in.short_text = str_field(j, "short", prefix + "short", true, kMaxShort);
  if (in.long_text.empty()) bad_request(prefix + "long: must not be empty");
  if (in.short_text.empty()) bad_request(prefix + "short: must not be empty");
  in.source = str_field(j, "source", prefix + "source", false, kMaxSource, "operator:" + actor);
  if (in.source.rfind("operator:", 0) != 0 && in.source.rfind("teacher:", 0) != 0) {
    bad_request(prefix + "source: expected \"operator:NAME\" or \"teacher:MODEL\"");
  }
  if (tokens && in.source.rfind("operator:", 0) == 0 && in.source != "operator:" + actor) {
    throw HttpError(ErrorKind::kForbidden, prefix + "source: \"" + in.source.substr(0, 80) +
                                               "\" is not the caller; an operator captions as \"operator:" + actor + "\"");
  }
  // Operators' captions are accepted as given; a teacher's wait for review.
  const auto status = store::parse_caption_status(str_field(j, "status", prefix + "status", false, 16,
                                                            in.source.rfind("teacher:", 0) == 0 ? "pending" : "accepted"));
  if (!status) bad_request(prefix + "status: expected pending, accepted or rejected");
  in.status = *status;
  return in;
}

Response add_caption(App& app, Request& req) {
  const auto id = id_param(req);
  const auto in = caption_input(json_body(req), req.actor, app.auth().enabled(), "");
  auto rec = app.db().write([&](store::Writer& c) {
    if (!store::get_image(c, id)) throw HttpError(ErrorKind::kNotFound, "image " + std::to_string(id) + " does not exist");
    auto r = store::insert_caption(c, id, in.long_text, in.short_text, in.source, in.status, req.actor);
    store::audit(c, req.actor, "caption.create", "caption:" + std::to_string(r.id),
                 {{"image_id", id}, {"status", r.status}, {"source", r.source}});
    return r;
  });
  app.caption_changed(rec.id);
  return Response::json(rec.to_json(), 201);
}

Response import_captions(App& app, Request& req) {
  if (req.body.empty()) bad_request("body: empty; expected JSONL, one caption a line");
  // The cap is checked before any line is stored: a refused import leaves nothing behind.
  constexpr long kMaxLines = 100000;
  const long lines = static_cast<long>(std::count(req.body.begin(), req.body.end(), '\n')) +
                     (req.body.back() == '\n' ? 0 : 1);
  if (lines > kMaxLines) bad_request("body: more than " + std::to_string(kMaxLines) + " lines; nothing was imported");
  std::istringstream in(req.body);
  std::string line;
  int n = 0, ok = 0, created = 0;
  nlohmann::json results = nlohmann::json::array();
  std::vector<std::int64_t> changed;
  while (std::getline(in, line)) {
    ++n;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    const std::string prefix = "line " + std::to_string(n) + ": ";
    nlohmann::json r = {{"line", n}};
    try {
      auto j = parse_request_json(line, prefix + "JSON");
      if (!j.is_object()) bad_request(prefix + "not a JSON object");
      const auto cap = caption_input(j, req.actor, app.auth().enabled(), prefix);
      std::optional<std::int64_t> image_id;
      std::string sha;
      if (field(j, "image_id")) image_id = int_field(j, "image_id", prefix + "image_id", true, 1, INT64_MAX);
      if (field(j, "image_sha256")) sha = str_field(j, "image_sha256", prefix + "image_sha256", true, 64);
      if (!image_id && sha.empty()) bad_request(prefix + "image_id: missing (give image_id or image_sha256)");
      auto [rec, is_new] = app.db().write([&](store::Writer& c) {
        std::optional<store::ImageRecord> img = image_id ? store::get_image(c, *image_id) : store::find_image_by_sha(c, sha);
        if (!img) throw HttpError(ErrorKind::kNotFound, prefix + "image " + (image_id ? std::to_string(*image_id) : sha) + " does not exist");
        if (auto existing = store::find_caption(c, img->id, cap.long_text, cap.short_text, cap.source)) {
          return std::make_pair(*existing, false);
        }
        auto rc = store::insert_caption(c, img->id, cap.long_text, cap.short_text, cap.source, cap.status, req.actor);
        store::audit(c, req.actor, "caption.import", "caption:" + std::to_string(rc.id),
                     {{"image_id", img->id}, {"status", rc.status}, {"source", rc.source}});
        return std::make_pair(rc, true);
      });
      r["ok"] = true;
      r["caption_id"] = rec.id;
      r["image_id"] = rec.image_id;
      r["created"] = is_new;
      r["status"] = rec.status;
      ++ok;
      if (is_new) {
        ++created;
        changed.push_back(rec.id);
      }
    } catch (const store::StorageFullError&) {
      // A full disk fails every later line too: the whole import answers 507 (App::handle).
      // The lines before it are stored; the import is idempotent, so it can be sent again.
      app.captions_changed(changed);
      throw;
    } catch (const Error& e) {
      auto er = error_response(e.kind(), e.what());
      r["ok"] = false;
      r["error"] = nlohmann::json::parse(er.body)["error"];
    }
    results.push_back(std::move(r));
  }
  app.captions_changed(changed);  // D_T updated once for the whole import
  return Response::json({{"lines", results.size()}, {"ok", ok}, {"created", created},
                         {"failed", static_cast<int>(results.size()) - ok}, {"results", results}},
                        created > 0 ? 201 : 200);
}

store::CaptionFilter caption_filter(const Request& req) {
  store::CaptionFilter f;
  if (auto s = query_enum(req, "status", {"pending", "accepted", "rejected"})) {
    f.status = store::parse_caption_status(*s);
  }
  if (auto s = req.query_param("source"); s && !s->empty()) f.source = *s;
  if (auto s = req.query_param("image_id"); s && !s->empty()) {
    Request tmp;
    tmp.path_params["image_id"] = *s;
    f.image_id = id_param(tmp, "image_id");
  }
  return f;
}

Response list_captions(App& app, Request& req) {
  const auto f = caption_filter(req);
  const auto p = page_from(req, app.config().max_list_limit);
  auto items = app.db().read([&](store::Reader& c) { return store::list_captions(c, f, one_more(p)); });
  return Response::json(page_json("captions", items, p));
}

Response export_captions(App& app, Request& req) {
  const auto f = caption_filter(req);
  std::string out;
  app.db().read([&](store::Reader& c) {
    store::Page p{1000, std::nullopt};
    for (;;) {
      auto items = store::list_captions(c, f, one_more(p));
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
  auto r = Response::text(std::move(out), "application/x-ndjson");
  r.headers.emplace_back("Content-Disposition", "attachment; filename=\"captions.jsonl\"");
  return r;
}

nlohmann::json caption_with_revisions(App& app, std::int64_t id) {
  auto [cap, revs] = app.db().read([&](store::Reader& c) {
    return std::make_pair(store::get_caption(c, id), store::caption_revisions(c, id));
  });
  if (!cap) throw HttpError(ErrorKind::kNotFound, "caption " + std::to_string(id) + " does not exist");
  auto j = cap->to_json();
  j["revisions"] = nlohmann::json::array();
  for (const auto& r : revs) {
    j["revisions"].push_back({{"revision", r.revision}, {"long", r.long_text}, {"short", r.short_text},
                              {"status", r.status}, {"editor", r.editor}, {"at", r.at}});
  }
  return j;
}

Response get_caption(App& app, Request& req) { return Response::json(caption_with_revisions(app, id_param(req))); }

Response patch_caption(App& app, Request& req) {
  const auto id = id_param(req);
  const auto j = json_body(req);
  store::CaptionEdit e;
  if (field(j, "long")) e.long_text = str_field(j, "long", "long", true, kMaxLong);
  if (field(j, "short")) e.short_text = str_field(j, "short", "short", true, kMaxShort);
  if (field(j, "status")) {
    e.status = store::parse_caption_status(str_field(j, "status", "status", true, 16));
    if (!e.status) bad_request("status: expected pending, accepted or rejected");
  }
  if (const auto* a = field(j, "action")) {  // "accept" / "reject" as a convenience
    if (!a->is_string() || (*a != "accept" && *a != "reject")) bad_request("action: expected \"accept\" or \"reject\"");
    e.status = *a == "accept" ? store::CaptionStatus::kAccepted : store::CaptionStatus::kRejected;
  }
  if (!e.long_text && !e.short_text && !e.status) bad_request("body: nothing to change (long, short, status or action)");
  if ((e.long_text && e.long_text->empty()) || (e.short_text && e.short_text->empty())) {
    bad_request(e.long_text && e.long_text->empty() ? "long: must not be empty" : "short: must not be empty");
  }
  app.db().write([&](store::Writer& c) {
    auto before = store::get_caption(c, id);
    if (!before) throw HttpError(ErrorKind::kNotFound, "caption " + std::to_string(id) + " does not exist");
    auto after = store::update_caption(c, id, e, req.actor);
    std::string action = "caption.edit";
    if (after.status != before->status) {
      action = after.status == store::CaptionStatus::kAccepted   ? "caption.accept"
               : after.status == store::CaptionStatus::kRejected ? "caption.reject"
                                                                 : "caption.reopen";
    }
    store::audit(c, req.actor, action, "caption:" + std::to_string(id),
                 {{"revision", after.revision}, {"from", before->status}, {"to", after.status}});
  });
  app.caption_changed(id);
  return Response::json(caption_with_revisions(app, id));
}

// A teacher_run job (teacher.hpp): 202 with the job, as POST /v1/jobs answers one; one
// at a time, as POST /v1/jobs refuses a duplicate.
Response teacher_run(App& app, Request& req) {
  if (!app.teacher()) {
    throw HttpError(ErrorKind::kConflict, "no teacher is configured (--teacher-url); operators caption instead");
  }
  const nlohmann::json j = req.body.empty() ? nlohmann::json::object() : json_body(req);
  const auto params = teacher_run_params(app.db(), j, app.config().llu_batch);
  auto job = app.db().write([&](store::Writer& c) {
    if (store::job_pending(c, "teacher_run")) {
      throw HttpError(ErrorKind::kConflict, "a teacher_run job is already queued or running");
    }
    const auto id = store::enqueue_job(c, "teacher_run", params);
    store::audit(c, req.actor, "job.create", "job:" + std::to_string(id),
                 {{"kind", "teacher_run"}, {"images", params["image_ids"].size()}, {"source", app.teacher()->source()}});
    return *store::get_job(c, id);
  });
  app.jobs().wake();
  return Response::json(job.to_json(), 202);
}

Response get_bank(App& app, Request&) {
  const auto m = app.serving();
  std::size_t seeds = 0;
  for (std::size_t i = 0; i < m->bank->size(); ++i) seeds += m->bank->meta(i).caption_id ? 0 : 1;
  // The bank is always the served version's own (embedded with its F_T).
  return Response::json({{"model_version", m->version},
                         {"bank_version", m->version},
                         {"size", m->bank->size()},
                         {"seed", seeds},
                         {"accepted", m->bank->size() - seeds},
                         {"dim", m->embed_dim()}});
}

Response rebuild_bank(App& app, Request& req) {
  auto job = app.db().write([&](store::Writer& c) {
    // One rebuild at a time, as POST /v1/jobs refuses a duplicate: a second would redo
    // the same work (500 queued in 0.2 s were seen).
    if (store::job_pending(c, "rebuild_bank")) {
      throw HttpError(ErrorKind::kConflict, "a rebuild_bank job is already queued or running");
    }
    const auto id = store::enqueue_job(c, "rebuild_bank", nlohmann::json::object());
    store::audit(c, req.actor, "job.create", "job:" + std::to_string(id), {{"kind", "rebuild_bank"}});
    return *store::get_job(c, id);
  });
  app.jobs().wake();
  return Response::json({{"job", job.to_json()}}, 202);
}

}  // namespace

void register_curation_routes(App& app) {
  App* a = &app;
  auto add = [&](const char* method, const char* path, const char* name, Response (*fn)(App&, Request&)) {
    app.add_route({method, path, Role::kOperator, name, [a, fn](Request& r) { return fn(*a, r); }});
  };
  add("GET", "/v1/images", "images_list", list_images);
  add("POST", "/v1/images", "images_upload", upload_images);
  add("GET", "/v1/images/{id}", "image_get", get_image);
  add("GET", "/v1/images/{id}/content", "image_content", image_content);
  add("DELETE", "/v1/images/{id}", "image_delete", delete_image);
  add("POST", "/v1/images/{id}/captions", "caption_create", add_caption);
  add("POST", "/v1/captions:import", "captions_import", import_captions);
  add("GET", "/v1/captions", "captions_list", list_captions);
  add("GET", "/v1/captions:export", "captions_export", export_captions);
  add("GET", "/v1/captions/{id}", "caption_get", get_caption);
  add("PATCH", "/v1/captions/{id}", "caption_patch", patch_caption);
  add("POST", "/v1/teacher:run", "teacher_run", teacher_run);
  add("GET", "/v1/bank", "bank_get", get_bank);
  add("POST", "/v1/bank:rebuild", "bank_rebuild", rebuild_bank);
}

}  // namespace olivia::server
