// Api: one typed call per route of API.md, and the SSE parser used by watch_job.
#include "olivia/client/api.hpp"

namespace olivia::client {

namespace {
using json = nlohmann::json;

// Some answers wrap the object ({"job": {...}}), some are the object itself.
const json& unwrap(const json& j, const char* key) {
  if (j.is_object() && j.contains(key) && j[key].is_object()) return j[key];
  return j;
}

std::string cursor_text(const json& j) {
  auto it = j.find("next_cursor");
  if (it == j.end() || it->is_null()) return "";
  return it->is_string() ? it->get<std::string>() : it->dump();
}

template <class T>
Page<T> page_of(const json& j, const char* key) {
  Page<T> p;
  p.raw = j;
  const json* list = &j;
  if (j.is_object()) {
    if (!j.contains(key) || !j[key].is_array()) {
      throw BadResponseError(200, "bad_response", std::string("list: no \"") + key + "\" array");
    }
    list = &j[key];
    p.next_cursor = cursor_text(j);
  } else if (!j.is_array()) {
    throw BadResponseError(200, "bad_response", std::string("list of ") + key + ": not JSON");
  }
  for (const auto& e : *list) p.items.push_back(T::from_json(e));
  return p;
}

std::string mime_of(const std::string& bytes) {
  if (bytes.size() >= 8 && bytes.compare(0, 8, "\x89PNG\r\n\x1a\n") == 0) return "image/png";
  if (bytes.size() >= 3 && static_cast<unsigned char>(bytes[0]) == 0xff &&
      static_cast<unsigned char>(bytes[1]) == 0xd8)
    return "image/jpeg";
  return "application/octet-stream";
}

json checked(const Response& r) {
  throw_if_error(r);
  return r.json();
}
}  // namespace

Api::Api(ClientConfig config) : client_(std::move(config)) {}

json Api::health() { return client_.get_json("/healthz"); }
json Api::ready() { return client_.get_json("/readyz"); }
json Api::openapi() { return client_.get_json("/v1/openapi.json"); }

PlanResult Api::plan(const PlanRequest& req) {
  return PlanResult::from_json(client_.post_json("/v1/plan", req.to_json()));
}

RetrieveResult Api::retrieve(const std::string& image_bytes, int k) {
  json body = {{"image", base64_encode(image_bytes)}};
  if (k > 0) body["k"] = k;
  return RetrieveResult::from_json(client_.post_json("/v1/retrieve", body));
}

EmbedResult Api::embed_images(const std::vector<std::string>& images) {
  json list = json::array();
  for (const auto& b : images) list.push_back(base64_encode(b));
  return EmbedResult::from_json(client_.post_json("/v1/embed/image", {{"images", list}}));
}

EmbedResult Api::embed_texts(const std::vector<std::string>& texts) {
  return EmbedResult::from_json(client_.post_json("/v1/embed/text", {{"texts", texts}}));
}

Page<Image> Api::list_images(const ListOptions& opt) {
  return page_of<Image>(client_.get_json("/v1/images" + opt.query()), "images");
}

std::vector<Image> Api::upload_images(const std::vector<UploadImage>& images) {
  std::vector<MultipartPart> parts;
  std::string robot;
  for (const auto& im : images) {
    parts.push_back({"image", im.bytes, im.filename, mime_of(im.bytes)});
    if (!im.robot_id.empty()) robot = im.robot_id;
  }
  if (!robot.empty()) parts.push_back({"robot_id", robot, "", ""});
  auto j = checked(client_.post_multipart("/v1/images", parts));
  std::vector<Image> out;
  if (j.is_object() && j.contains("images") && j["images"].is_array()) {
    for (const auto& e : j["images"]) out.push_back(Image::from_json(e));
  } else if (j.is_array()) {
    for (const auto& e : j) out.push_back(Image::from_json(e));
  } else {
    out.push_back(Image::from_json(unwrap(j, "image")));
  }
  return out;
}

Image Api::get_image(std::int64_t id) {
  return Image::from_json(unwrap(client_.get_json("/v1/images/" + std::to_string(id)), "image"));
}

std::string Api::get_image_content(std::int64_t id) {
  auto r = client_.get("/v1/images/" + std::to_string(id) + "/content");
  throw_if_error(r);
  return r.body;
}

void Api::delete_image(std::int64_t id) { throw_if_error(client_.del("/v1/images/" + std::to_string(id))); }

Caption Api::add_caption(std::int64_t image_id, const std::string& long_text, const std::string& short_text,
                         const std::string& source) {
  json body = {{"long", long_text}, {"short", short_text}};
  if (!source.empty()) body["source"] = source;
  auto j = client_.post_json("/v1/images/" + std::to_string(image_id) + "/captions", body);
  return Caption::from_json(unwrap(j, "caption"));
}

ImportResult Api::import_captions(const std::string& jsonl) {
  auto r = client_.post("/v1/captions:import", jsonl, "application/x-ndjson");
  return ImportResult::from_json(checked(r));
}

std::string Api::export_captions(const ListOptions& opt) {
  auto r = client_.get("/v1/captions:export" + opt.query());
  throw_if_error(r);
  return r.body;
}

Page<Caption> Api::list_captions(const ListOptions& opt) {
  return page_of<Caption>(client_.get_json("/v1/captions" + opt.query()), "captions");
}

Caption Api::get_caption(std::int64_t id) {
  return Caption::from_json(unwrap(client_.get_json("/v1/captions/" + std::to_string(id)), "caption"));
}

Caption Api::patch_caption(std::int64_t id, const CaptionPatch& patch) {
  auto j = client_.patch_json("/v1/captions/" + std::to_string(id), patch.to_json());
  return Caption::from_json(unwrap(j, "caption"));
}

Caption Api::accept_caption(std::int64_t id) {
  CaptionPatch p;
  p.status = "accepted";
  return patch_caption(id, p);
}

Caption Api::reject_caption(std::int64_t id) {
  CaptionPatch p;
  p.status = "rejected";
  return patch_caption(id, p);
}

json Api::run_teacher(const json& params) { return client_.post_json("/v1/teacher:run", params); }
json Api::bank() { return client_.get_json("/v1/bank"); }
Job Api::rebuild_bank() {
  return Job::from_json(unwrap(client_.post_json("/v1/bank:rebuild", json::object()), "job"));
}

Job Api::create_job(const std::string& kind, const json& params) {
  auto j = client_.post_json("/v1/jobs", {{"kind", kind}, {"params", params}});
  return Job::from_json(unwrap(j, "job"));
}

Page<Job> Api::list_jobs(const ListOptions& opt) {
  return page_of<Job>(client_.get_json("/v1/jobs" + opt.query()), "jobs");
}

Job Api::get_job(std::int64_t id) {
  return Job::from_json(unwrap(client_.get_json("/v1/jobs/" + std::to_string(id)), "job"));
}

Job Api::cancel_job(std::int64_t id) {
  auto j = client_.post_json("/v1/jobs/" + std::to_string(id) + "/cancel", json::object());
  return Job::from_json(unwrap(j, "job"));
}

Job Api::watch_job(std::int64_t id, const std::function<bool(const JobEvent&)>& on_event) {
  const std::string base = "/v1/jobs/" + std::to_string(id);
  bool keep_going = true;
  SseParser parser([&](const SseParser::Event& e) {
    keep_going = on_event(to_job_event(e));
    return keep_going;
  });
  std::string err;
  int status = client_.get_stream(base + "/events", [&](std::string_view chunk) { return parser.feed(chunk); }, &err);
  if (status < 200 || status >= 300) {
    Response r;
    r.status = status;
    r.body = err;
    throw_if_error(r);
  }
  if (keep_going) parser.finish();
  return get_job(id);
}

std::vector<Model> Api::list_models() {
  return page_of<Model>(client_.get_json("/v1/models"), "models").items;
}

Model Api::get_model(const std::string& version) {
  return Model::from_json(unwrap(client_.get_json("/v1/models/" + url_encode(version)), "model"));
}

Model Api::activate_model(const std::string& version) {
  auto j = client_.post_json("/v1/models/" + url_encode(version) + "/activate", json::object());
  const json& m = unwrap(j, "model");
  if (m.is_object() && m.contains("version") && m.contains("created_at")) return Model::from_json(m);
  return get_model(version);  // the answer was only a status: read the model back
}

// ---- SSE --------------------------------------------------------------------------

bool SseParser::feed(std::string_view chunk) {
  buf_.append(chunk);
  std::size_t start = 0;
  for (;;) {
    auto nl = buf_.find('\n', start);
    if (nl == std::string::npos) break;
    std::string_view l(buf_.data() + start, nl - start);
    if (!l.empty() && l.back() == '\r') l.remove_suffix(1);
    start = nl + 1;
    if (!line(l)) {
      buf_.erase(0, start);
      return false;
    }
  }
  buf_.erase(0, start);
  return true;
}

bool SseParser::finish() {
  if (!buf_.empty()) {
    std::string rest = std::move(buf_);
    buf_.clear();
    if (!line(rest)) return false;
  }
  return line("");
}

bool SseParser::line(std::string_view l) {
  if (l.empty()) {
    if (!has_data_) {
      cur_ = Event{};
      return true;
    }
    Event e = std::move(cur_);
    cur_ = Event{};
    has_data_ = false;
    return cb_(e);
  }
  if (l.front() == ':') return true;  // a comment / keep-alive
  auto colon = l.find(':');
  std::string_view field = l.substr(0, colon), value;
  if (colon != std::string_view::npos) {
    value = l.substr(colon + 1);
    if (!value.empty() && value.front() == ' ') value.remove_prefix(1);
  }
  if (field == "data") {
    if (has_data_) cur_.data += '\n';
    cur_.data.append(value);
    has_data_ = true;
  } else if (field == "event") {
    cur_.event = std::string(value);
  } else if (field == "id") {
    cur_.id = std::string(value);
  }
  return true;
}

JobEvent to_job_event(const SseParser::Event& e) {
  JobEvent je;
  je.event = e.event;
  je.id = e.id;
  try {
    je.data = json::parse(e.data);
  } catch (const json::exception&) {
    je.data = e.data;
  }
  const json& j = unwrap(je.data, "job");
  if (j.is_object() && (j.contains("state") || j.contains("progress"))) {
    try {
      je.job = Job::from_json(j);
    } catch (const ClientError&) {
    }
  }
  return je;
}

}  // namespace olivia::client
