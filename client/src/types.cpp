// Parsing of API answers into the typed results, and the small encoders they need.
#include "olivia/client/types.hpp"

#include <cctype>
#include <cstring>
#include <initializer_list>

#include "olivia/base/base64.hpp"
#include "olivia/base/file_io.hpp"
#include "olivia/client/errors.hpp"

namespace olivia::client {

namespace {
using json = nlohmann::json;

[[noreturn]] void bad(const std::string& what) { throw BadResponseError(200, "bad_response", what); }

// A field as text (a string as it is, another value as its JSON); nullopt when absent or null.
std::optional<std::string> opt_str(const json& j, const char* key) {
  auto it = j.find(key);
  if (it == j.end() || it->is_null()) return std::nullopt;
  return it->is_string() ? it->get<std::string>() : it->dump();
}
std::string str(const json& j, const char* key) { return opt_str(j, key).value_or(""); }
double num(const json& j, const char* key, double dflt = 0) {
  auto it = j.find(key);
  return it != j.end() && it->is_number() ? it->get<double>() : dflt;
}
std::optional<std::int64_t> opt_int64(const json& j, const char* key) {
  auto it = j.find(key);
  if (it == j.end() || !it->is_number()) return std::nullopt;
  return it->get<std::int64_t>();
}
std::int64_t int64(const json& j, const char* key, std::int64_t dflt = 0) {
  return opt_int64(j, key).value_or(dflt);
}
json obj(const json& j, const char* key) {
  auto it = j.find(key);
  return it != j.end() && !it->is_null() ? *it : json::object();
}
// The first of `keys` whose value is an array, or nullptr when none is.
const json* first_array(const json& j, std::initializer_list<const char*> keys) {
  for (const char* key : keys) {
    auto it = j.find(key);
    if (it != j.end() && it->is_array()) return &*it;
  }
  return nullptr;
}
void need_object(const json& j, const char* what) {
  if (!j.is_object()) bad(std::string(what) + ": expected a JSON object");
}
}  // namespace

// ---- encoders -------------------------------------------------------------------

std::string base64_encode(const std::string& in) { return olivia::base64_encode(in); }

std::string base64_decode(const std::string& in) {
  std::size_t at = 0;
  auto bytes = olivia::base64_decode(in, &at);
  if (!bytes) {
    throw InvalidRequestError(400, "invalid_request",
                              at == in.size() ? std::string("base64: truncated or too much padding")
                                              : "base64: invalid character at offset " + std::to_string(at));
  }
  return std::move(*bytes);
}

std::string url_encode(const std::string& s) {
  static const char* hex = "0123456789ABCDEF";
  std::string out;
  for (unsigned char c : s) {
    if (std::isalnum(c) || c == '-' || c == '_' || c == '.' || c == '~') {
      out += static_cast<char>(c);
    } else {
      out += '%';
      out += hex[c >> 4];
      out += hex[c & 15];
    }
  }
  return out;
}

std::string ListOptions::query() const {
  std::string q;
  auto add = [&](const std::string& k, const std::string& v) {
    q += q.empty() ? '?' : '&';
    q += url_encode(k) + "=" + url_encode(v);
  };
  if (limit > 0) add("limit", std::to_string(limit));
  if (!cursor.empty()) add("cursor", cursor);
  for (const auto& [k, v] : filters) {
    if (!v.empty()) add(k, v);
  }
  return q;
}

std::string read_file_bytes(const std::string& path) { return olivia::read_file(path); }

// ---- requests -------------------------------------------------------------------

Lidar Lidar::from_points(std::vector<std::array<float, 3>> p) {
  Lidar l;
  l.points = std::move(p);
  return l;
}
Lidar Lidar::from_bytes(std::string format, std::string bytes) {
  Lidar l;
  l.format = std::move(format);
  l.data = std::move(bytes);
  return l;
}
Lidar Lidar::from_file(const std::string& path) {
  auto bytes = read_file_bytes(path);
  auto ends = [&](const char* ext) {
    auto n = std::strlen(ext);
    return path.size() >= n && path.compare(path.size() - n, n, ext) == 0;
  };
  if (ends(".pcd")) return from_bytes("pcd", std::move(bytes));
  if (ends(".json")) {
    json j;
    try {
      j = json::parse(bytes);
    } catch (const json::exception& e) {
      throw Error(ErrorKind::kInvalidArgument, path + ": " + e.what());
    }
    if (j.is_object() && j.contains("points")) j = j["points"];
    if (!j.is_array()) throw Error(ErrorKind::kInvalidArgument, path + ": expected [[x,y,z], ...]");
    std::vector<std::array<float, 3>> pts;
    for (const auto& p : j) {
      if (!p.is_array() || p.size() < 3) throw Error(ErrorKind::kInvalidArgument, path + ": a point is not [x,y,z]");
      pts.push_back({p[0].get<float>(), p[1].get<float>(), p[2].get<float>()});
    }
    return from_points(std::move(pts));
  }
  if (bytes.size() % 12 != 0) {
    throw Error(ErrorKind::kInvalidArgument,
                path + ": expected float32 xyz triples (a multiple of 12 bytes), got " +
                    std::to_string(bytes.size()) + " bytes");
  }
  return from_bytes("xyz_f32", std::move(bytes));
}

json Lidar::to_json() const {
  if (!data.empty() || !format.empty()) return {{"format", format}, {"data", base64_encode(data)}};
  json pts = json::array();
  for (const auto& p : points) pts.push_back({p[0], p[1], p[2]});
  return {{"points", pts}};
}

json PlanRequest::to_json() const {
  json g = {{"x", goal.x}, {"y", goal.y}};
  if (goal.has_phi) g["phi"] = goal.phi;
  json j = {{"image", base64_encode(image)}, {"lidar", lidar.to_json()}, {"goal", g}, {"store", store}};
  if (!robot_id.empty()) j["robot_id"] = robot_id;
  if (velocity) j["velocity"] = {{"v", velocity->v}, {"omega", velocity->omega}};
  if (shield) j["shield"] = *shield;
  return j;
}

json CaptionPatch::to_json() const {
  json j = json::object();
  if (status) j["status"] = *status;
  if (long_text) j["long"] = *long_text;
  if (short_text) j["short"] = *short_text;
  return j;
}

// ---- results --------------------------------------------------------------------

PlanResult PlanResult::from_json(const json& j) {
  need_object(j, "plan");
  PlanResult r;
  r.raw = j;
  r.model_version = str(j, "model_version");
  if (!j.contains("trajectories") || !j["trajectories"].is_array()) bad("plan: no trajectories");
  for (const auto& t : j["trajectories"]) {
    Trajectory tr;
    tr.score = num(t, "score");
    for (const auto& p : t.value("poses", json::array())) {
      if (!p.is_array() || p.size() < 3) bad("plan: a pose is not [x, y, phi]");
      tr.poses.push_back({p[0].get<double>(), p[1].get<double>(), p[2].get<double>()});
      if (p.size() >= 4 && p[3].is_number()) tr.times.push_back(p[3].get<double>());
    }
    r.trajectories.push_back(std::move(tr));
  }
  r.selected = static_cast<int>(int64(j, "selected", -1));
  auto control = obj(j, "control");
  r.v = num(control, "v");
  r.omega = num(control, "omega");
  const auto goal = obj(j, "goal");
  r.goal.distance = num(goal, "distance");
  r.goal.bearing = num(goal, "bearing");
  r.goal.mode = str(goal, "mode");
  r.goal.reached = goal.value("reached", false);
  const auto shield = obj(j, "shield");
  r.shield.enabled = shield.value("enabled", false);
  r.shield.action = str(shield, "action");
  r.shield.original = static_cast<int>(int64(shield, "original", -1));
  auto ctx = obj(j, "context");
  r.context.caption_id = opt_int64(ctx, "caption_id");
  r.context.caption = str(ctx, "caption");
  r.context.similarity = num(ctx, "similarity");
  r.image_id = opt_int64(j, "image_id");
  const json timing = obj(j, "timing_ms");
  for (const auto& [k, v] : timing.items()) {
    if (v.is_number()) r.timing_ms[k] = v.get<double>();
  }
  return r;
}

RetrieveResult RetrieveResult::from_json(const json& j) {
  need_object(j, "retrieve");
  RetrieveResult r;
  r.raw = j;
  r.model_version = str(j, "model_version");
  const json* list = first_array(j, {"results", "captions", "neighbours", "neighbors", "matches"});
  if (!list) bad("retrieve: no results array");
  for (const auto& e : *list) {
    RetrievedCaption c;
    c.caption_id = opt_int64(e, "caption_id");
    if (!c.caption_id) c.caption_id = opt_int64(e, "id");
    c.caption = str(e, "caption");
    if (c.caption.empty()) c.caption = str(e, "long");
    if (c.caption.empty()) c.caption = str(e, "text");
    c.similarity = num(e, "similarity");
    r.results.push_back(std::move(c));
  }
  return r;
}

EmbedResult EmbedResult::from_json(const json& j) {
  need_object(j, "embed");
  EmbedResult r;
  r.raw = j;
  r.model_version = str(j, "model_version");
  if (!j.contains("embeddings") || !j["embeddings"].is_array()) bad("embed: no embeddings");
  for (const auto& e : j["embeddings"]) r.embeddings.push_back(e.get<std::vector<float>>());
  return r;
}

Image Image::from_json(const json& j) {
  need_object(j, "image");
  Image i;
  i.raw = j;
  i.id = int64(j, "id");
  i.sha256 = str(j, "sha256");
  i.mime = str(j, "mime");
  i.status = str(j, "status");
  i.origin = str(j, "origin");
  i.created_at = str(j, "created_at");
  i.robot_id = opt_str(j, "robot_id");
  i.width = static_cast<int>(int64(j, "width"));
  i.height = static_cast<int>(int64(j, "height"));
  i.bytes = int64(j, "bytes");
  i.created = j.value("created", true);
  return i;
}

Caption Caption::from_json(const json& j) {
  need_object(j, "caption");
  Caption c;
  c.raw = j;
  c.id = int64(j, "id");
  c.image_id = int64(j, "image_id");
  c.long_text = str(j, "long");
  c.short_text = str(j, "short");
  c.source = str(j, "source");
  c.status = str(j, "status");
  c.reviewer = opt_str(j, "reviewer");
  c.revision = static_cast<int>(int64(j, "revision", 1));
  c.created_at = str(j, "created_at");
  c.updated_at = str(j, "updated_at");
  if (j.contains("revisions") && j["revisions"].is_array()) {
    for (const auto& r : j["revisions"]) {
      CaptionRevision v;
      v.revision = static_cast<int>(int64(r, "revision"));
      v.long_text = str(r, "long");
      v.short_text = str(r, "short");
      v.status = str(r, "status");
      v.editor = str(r, "editor");
      v.at = str(r, "at");
      c.revisions.push_back(std::move(v));
    }
  }
  return c;
}

ImportResult ImportResult::from_json(const json& j) {
  ImportResult r;
  r.raw = j;
  const json* list = &j;
  if (j.is_object()) {
    list = first_array(j, {"results", "lines"});
    if (!list) bad("captions import: no per-line results");
  } else if (!j.is_array()) {
    bad("captions import: expected an object or an array");
  }
  int n = 0;
  for (const auto& e : *list) {
    ImportLine l;
    l.raw = e;
    l.line = static_cast<int>(int64(e, "line", n + 1));
    l.status = str(e, "status");
    l.caption_id = opt_int64(e, "caption_id");
    if (e.contains("error")) {
      const auto& err = e["error"];
      l.error = err.is_object() ? str(err, "message") : (err.is_string() ? err.get<std::string>() : "");
    }
    const bool failed = (e.contains("ok") && e["ok"].is_boolean() && !e["ok"].get<bool>()) || !l.error.empty() || l.status == "error" || l.status == "failed" || l.status == "rejected";
    (failed ? r.failed : r.ok) += 1;
    r.lines.push_back(std::move(l));
    ++n;
  }
  return r;
}

Job Job::from_json(const json& j) {
  need_object(j, "job");
  Job job;
  job.raw = j;
  job.id = int64(j, "id");
  job.kind = str(j, "kind");
  job.state = str(j, "state");
  auto it = j.find("progress");
  if (it != j.end() && it->is_number()) {
    job.progress = it->get<double>();
  } else if (it != j.end() && it->is_object()) {
    job.progress = num(*it, "fraction");
    job.step = int64(*it, "step");
    if ((*it).contains("loss") && (*it)["loss"].is_number()) job.loss = (*it)["loss"].get<double>();
  }
  if (j.contains("step")) job.step = int64(j, "step", job.step);
  if (j.contains("loss") && j["loss"].is_number()) job.loss = j["loss"].get<double>();
  job.params = obj(j, "params");
  job.metrics = obj(j, "metrics");
  job.error = opt_str(j, "error");
  job.created_at = str(j, "created_at");
  return job;
}

Model Model::from_json(const json& j) {
  need_object(j, "model");
  Model m;
  m.raw = j;
  m.version = str(j, "version");
  if (m.version.empty()) bad("model: no version");
  m.parent = opt_str(j, "parent");
  m.active = j.value("active", false);
  m.card = obj(j, "card");
  m.metrics = obj(j, "metrics");
  m.created_at = str(j, "created_at");
  return m;
}

}  // namespace olivia::client
