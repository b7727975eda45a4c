// Curation (operator role): images of the LLU buffer and uploads, captions with
// revisions, JSONL import/export, the teacher, and the text bank D_T.
#include <algorithm>
#include <sstream>

#include "inputs.hpp"
#include "olivia/server/auth.hpp"
#include "olivia/server/curation_service.hpp"
#include "olivia/store/storage.hpp"
#include "routes.hpp"

namespace olivia::server {

namespace {

constexpr std::size_t kMaxLong = 8192, kMaxShort = 2048, kMaxSource = 128;

// What the handlers use: the curation service, the config's limits, and whether the
// daemon requires tokens (then a caption's "operator:NAME" must be the caller).
struct CurationRoutes {
  CurationService& curation;
  const ServerConfig& config;
  const TokenAuth& auth;
};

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

Response list_images(CurationRoutes& r, Request& req) {
  store::ImageFilter f;
  if (auto s = query_enum(req, "status", {"buffered", "captioned", "trained", "rejected"})) {
    f.status = store::parse_image_status(*s);
  }
  if (auto r = req.query_param("robot_id"); r && !r->empty()) f.robot_id = *r;
  const auto p = page_from(req, r.config.max_list_limit);
  auto items = r.curation.list_images(f, one_more(p));
  return Response::json(page_json("images", items, p));
}

Response upload_images(CurationRoutes& r, Request& req) {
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
  if (blobs.size() > static_cast<std::size_t>(r.config.max_batch)) {
    throw HttpError(ErrorKind::kTooLarge, "images: more than --max-batch " + std::to_string(r.config.max_batch));
  }
  // Validate every image before storing any; each decoded frame is embedded and
  // dropped before the next is decoded.
  std::vector<CurationService::Upload> ups;
  for (auto& [name, bytes] : blobs) ups.push_back(r.curation.check_upload(std::move(bytes), name));
  nlohmann::json out = nlohmann::json::array();
  bool any_created = false;
  for (auto& u : ups) {
    auto [rec, created] = r.curation.store_upload(u, robot, "upload", req.actor);
    any_created = any_created || created;
    auto j = rec.to_json();
    j["created"] = created;
    out.push_back(j);
  }
  return Response::json({{"images", out}}, any_created ? 201 : 200);
}

Response get_image(CurationRoutes& r, Request& req) {
  auto [img, caps] = r.curation.image_with_captions(id_param(req));
  auto j = img.to_json();
  j["captions"] = nlohmann::json::array();
  for (const auto& c : caps) j["captions"].push_back(c.to_json());
  return Response::json(j);
}

Response image_content(CurationRoutes& r, Request& req) {
  const auto img = r.curation.image(id_param(req));
  auto res = Response::text(r.curation.image_bytes(img), img.mime);
  res.headers.emplace_back("Cache-Control", "private, max-age=86400, immutable");
  return res;
}

Response delete_image(CurationRoutes& r, Request& req) {
  const auto id = id_param(req);
  r.curation.delete_image(id, req.actor);
  return Response::json({{"deleted", id}});
}

using CaptionInput = CurationService::NewCaption;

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

Response add_caption(CurationRoutes& r, Request& req) {
  const auto id = id_param(req);
  const auto in = caption_input(json_body(req), req.actor, r.auth.enabled(), "");
  return Response::json(r.curation.add_caption(id, in, req.actor).to_json(), 201);
}

Response import_captions(CurationRoutes& r, Request& req) {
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
    nlohmann::json row = {{"line", n}};
    try {
      auto j = parse_request_json(line, prefix + "JSON");
      if (!j.is_object()) bad_request(prefix + "not a JSON object");
      const auto cap = caption_input(j, req.actor, r.auth.enabled(), prefix);
      std::optional<std::int64_t> image_id;
      std::string sha;
      if (field(j, "image_id")) image_id = int_field(j, "image_id", prefix + "image_id", true, 1, INT64_MAX);
      if (field(j, "image_sha256")) sha = str_field(j, "image_sha256", prefix + "image_sha256", true, 64);
      if (!image_id && sha.empty()) bad_request(prefix + "image_id: missing (give image_id or image_sha256)");
      auto [rec, is_new] = r.curation.import_caption(image_id, sha, cap, req.actor, prefix);
      row["ok"] = true;
      row["caption_id"] = rec.id;
      row["image_id"] = rec.image_id;
      row["created"] = is_new;
      row["status"] = rec.status;
      ++ok;
      if (is_new) {
        ++created;
        changed.push_back(rec.id);
      }
    } catch (const store::StorageFullError&) {
      // A full disk fails every later line too: the whole import answers 507 (App::handle).
      // The lines before it are stored; the import is idempotent, so it can be sent again.
      r.curation.captions_changed(changed);
      throw;
    } catch (const Error& e) {
      auto er = error_response(e.kind(), e.what());
      row["ok"] = false;
      row["error"] = nlohmann::json::parse(er.body)["error"];
    }
    results.push_back(std::move(row));
  }
  r.curation.captions_changed(changed);  // D_T updated once for the whole import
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

Response list_captions(CurationRoutes& r, Request& req) {
  const auto f = caption_filter(req);
  const auto p = page_from(req, r.config.max_list_limit);
  auto items = r.curation.list_captions(f, one_more(p));
  return Response::json(page_json("captions", items, p));
}

Response export_captions(CurationRoutes& r, Request& req) {
  auto res = Response::text(r.curation.export_captions(caption_filter(req)), "application/x-ndjson");
  res.headers.emplace_back("Content-Disposition", "attachment; filename=\"captions.jsonl\"");
  return res;
}

nlohmann::json caption_with_revisions(CurationRoutes& r, std::int64_t id) {
  auto [cap, revs] = r.curation.caption_with_revisions(id);
  auto j = cap.to_json();
  j["revisions"] = nlohmann::json::array();
  for (const auto& v : revs) {
    j["revisions"].push_back({{"revision", v.revision}, {"long", v.long_text}, {"short", v.short_text},
                              {"status", v.status}, {"editor", v.editor}, {"at", v.at}});
  }
  return j;
}

Response get_caption(CurationRoutes& r, Request& req) { return Response::json(caption_with_revisions(r, id_param(req))); }

Response patch_caption(CurationRoutes& r, Request& req) {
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
  r.curation.edit_caption(id, e, req.actor);
  return Response::json(caption_with_revisions(r, id));
}

// A teacher_run job (teacher.hpp): 202 with the job, as POST /v1/jobs answers one; one
// at a time, as POST /v1/jobs refuses a duplicate.
Response teacher_run(CurationRoutes& r, Request& req) {
  const nlohmann::json j = req.body.empty() ? nlohmann::json::object() : json_body(req);
  return Response::json(r.curation.teacher_run(j, req.actor).to_json(), 202);
}

Response get_bank(CurationRoutes& r, Request&) {
  const auto b = r.curation.bank();
  // The bank is always the served version's own (embedded with its F_T).
  return Response::json({{"model_version", b.model_version},
                         {"bank_version", b.model_version},
                         {"size", b.size},
                         {"seed", b.seeds},
                         {"accepted", b.size - b.seeds},
                         {"dim", b.dim}});
}

// One rebuild at a time, as POST /v1/jobs refuses a duplicate: a second would redo the
// same work (JobService::create).
Response rebuild_bank(CurationRoutes& r, Request& req) {
  return Response::json({{"job", r.curation.rebuild_bank(req.actor).to_json()}}, 202);
}

}  // namespace

void register_curation_routes(Router& router, CurationService& curation, const ServerConfig& config,
                              const TokenAuth& auth) {
  const auto r = std::make_shared<CurationRoutes>(CurationRoutes{curation, config, auth});
  add_route(router, r, "GET", "/v1/images", Role::kOperator, "images_list", list_images);
  add_route(router, r, "POST", "/v1/images", Role::kOperator, "images_upload", upload_images);
  add_route(router, r, "GET", "/v1/images/{id}", Role::kOperator, "image_get", get_image);
  add_route(router, r, "GET", "/v1/images/{id}/content", Role::kOperator, "image_content", image_content);
  add_route(router, r, "DELETE", "/v1/images/{id}", Role::kOperator, "image_delete", delete_image);
  add_route(router, r, "POST", "/v1/images/{id}/captions", Role::kOperator, "caption_create", add_caption);
  add_route(router, r, "POST", "/v1/captions:import", Role::kOperator, "captions_import", import_captions);
  add_route(router, r, "GET", "/v1/captions", Role::kOperator, "captions_list", list_captions);
  add_route(router, r, "GET", "/v1/captions:export", Role::kOperator, "captions_export", export_captions);
  add_route(router, r, "GET", "/v1/captions/{id}", Role::kOperator, "caption_get", get_caption);
  add_route(router, r, "PATCH", "/v1/captions/{id}", Role::kOperator, "caption_patch", patch_caption);
  add_route(router, r, "POST", "/v1/teacher:run", Role::kOperator, "teacher_run", teacher_run);
  add_route(router, r, "GET", "/v1/bank", Role::kOperator, "bank_get", get_bank);
  add_route(router, r, "POST", "/v1/bank:rebuild", Role::kOperator, "bank_rebuild", rebuild_bank);
}

}  // namespace olivia::server
