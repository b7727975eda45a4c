#include "inputs.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <limits>

#include "olivia/base/base64.hpp"
#include "olivia/base/sha256.hpp"
#include "olivia/server/json_parse.hpp"

namespace olivia::server {

nlohmann::json json_body(const Request& req) {
  // Only application/json: text/plain, form-encoded and type-less bodies are what a page
  // on another site can send without a CORS preflight (SECURITY.md).
  std::string base = req.header("content-type");
  base = base.substr(0, base.find(';'));
  base.erase(0, std::min(base.find_first_not_of(" \t"), base.size()));
  base.erase(base.find_last_not_of(" \t") + 1);
  std::transform(base.begin(), base.end(), base.begin(),
                 [](unsigned char ch) { return static_cast<char>(std::tolower(ch)); });
  if (base != "application/json") {
    throw HttpError(ErrorKind::kUnsupported,
                    "body: expected Content-Type: application/json, got " +
                        (base.empty() ? std::string("none") : base.substr(0, 100)) +
                        " (curl: -H 'Content-Type: application/json')");
  }
  if (req.body.empty()) bad_request("body: empty; expected a JSON object");
  auto j = parse_request_json(req.body, "body");
  if (j.is_discarded()) bad_request("body: malformed JSON");
  if (!j.is_object()) bad_request("body: expected a JSON object");
  return j;
}

nlohmann::json parse_request_json(std::string_view text, const std::string& what) {
  if (auto problem = json_limits_problem(text); !problem.empty()) bad_request(what + ": " + problem);
  return parse_json(text);
}

const nlohmann::json* field(const nlohmann::json& obj, const char* key) {
  auto it = obj.find(key);
  if (it == obj.end() || it->is_null()) return nullptr;
  return &*it;
}

std::string str_field(const nlohmann::json& obj, const char* key, const std::string& name, bool required,
                      std::size_t max_len, const std::string& fallback) {
  const auto* v = field(obj, key);
  if (!v) {
    if (required) bad_request(name + ": missing (a string)");
    return fallback;
  }
  if (!v->is_string()) bad_request(name + ": expected a string, got " + std::string(v->type_name()));
  const auto& s = v->get_ref<const std::string&>();
  if (s.size() > max_len) bad_request(name + ": longer than " + std::to_string(max_len) + " bytes");
  return s;
}

double num_field(const nlohmann::json& obj, const char* key, const std::string& name, bool required,
                 double fallback) {
  const auto* v = field(obj, key);
  if (!v) {
    if (required) bad_request(name + ": missing (a number)");
    return fallback;
  }
  if (!v->is_number()) bad_request(name + ": expected a number, got " + std::string(v->type_name()));
  const double d = v->get<double>();
  if (!std::isfinite(d)) bad_request(name + ": expected a finite number");
  return d;
}

std::int64_t int_field(const nlohmann::json& obj, const char* key, const std::string& name, bool required,
                       std::int64_t lo, std::int64_t hi, std::int64_t fallback) {
  const auto* v = field(obj, key);
  if (!v) {
    if (required) bad_request(name + ": missing (an integer)");
    return fallback;
  }
  if (!v->is_number_integer()) bad_request(name + ": expected an integer, got " + std::string(v->type_name()));
  const auto n = v->get<std::int64_t>();
  if (n < lo || n > hi) {
    bad_request(name + ": " + std::to_string(n) + " is outside [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  return n;
}

bool bool_field(const nlohmann::json& obj, const char* key, const std::string& name, bool fallback) {
  const auto* v = field(obj, key);
  if (!v) return fallback;
  if (!v->is_boolean()) bad_request(name + ": expected true or false, got " + std::string(v->type_name()));
  return v->get<bool>();
}

// The bytes of a base64 field (olivia_base's decoder), after a data URL prefix
// ("data:image/png;base64,") if there is one; a 400 naming the field otherwise.
std::string base64_decode(const std::string& in, const std::string& name) {
  std::string_view text = in;
  if (text.starts_with("data:")) {
    const auto comma = text.find(',');
    if (comma == std::string_view::npos) bad_request(name + ": a data URL without ','");
    text.remove_prefix(comma + 1);
  }
  std::size_t at = 0;
  auto bytes = olivia::base64_decode(text, &at);
  if (!bytes) {
    bad_request(name + ": not valid base64 (" +
                (at == text.size() ? std::string("truncated")
                                   : "bad character at offset " + std::to_string(at + (in.size() - text.size()))) +
                ")");
  }
  return std::move(*bytes);
}

namespace {
std::int64_t parse_int(const std::string& s, const std::string& name) {
  if (s.empty() || s.size() > 18) bad_request(name + ": expected an integer");
  std::int64_t v = 0;
  for (char ch : s) {
    if (ch < '0' || ch > '9') bad_request(name + ": expected a non-negative integer, got '" + s.substr(0, 40) + "'");
    v = v * 10 + (ch - '0');
  }
  return v;
}
}  // namespace

store::Page page_from(const Request& req, int max_limit) {
  store::Page p;
  p.limit = std::min(100, max_limit);
  if (auto l = req.query_param("limit")) {
    auto v = parse_int(*l, "limit");
    if (v < 1) bad_request("limit: must be at least 1");
    p.limit = static_cast<int>(std::min<std::int64_t>(v, max_limit));
  }
  if (auto c = req.query_param("cursor"); c && !c->empty()) p.cursor = parse_int(*c, "cursor");
  return p;
}

std::int64_t id_param(const Request& req, const char* name) {
  auto it = req.path_params.find(name);
  if (it == req.path_params.end()) bad_request(std::string(name) + ": missing");
  const auto& s = it->second;
  bool digits = !s.empty() && s.size() <= 18;
  for (char ch : s) digits = digits && ch >= '0' && ch <= '9';
  if (!digits) throw HttpError(ErrorKind::kNotFound, std::string(name) + ": '" + s.substr(0, 40) + "' is not a known id");
  return std::stoll(s);
}

model::ImageLimits image_limits(const ServerConfig& c) {
  model::ImageLimits l;
  l.max_bytes = static_cast<std::size_t>(c.max_body_bytes);
  l.max_pixels = static_cast<std::uint64_t>(c.max_image_pixels);
  return l;
}

ImageUpload decode_image_upload(std::string bytes, const std::string& name, const ServerConfig& c,
                                int model_image_size) {
  if (bytes.empty()) bad_request(name + ": empty image");
  ImageUpload u;
  const auto* data = reinterpret_cast<const std::uint8_t*>(bytes.data());
  auto decoded = with_field(name, [&] {
    return model::decode_image_for_model(data, bytes.size(), model_image_size, image_limits(c));
  });
  u.rgb = std::move(decoded.rgb);
  u.width = static_cast<int>(decoded.original.width);
  u.height = static_cast<int>(decoded.original.height);
  u.mime = decoded.original.format == model::ImageFormat::kPng ? "image/png" : "image/jpeg";
  u.sha256 = olivia::sha256_hex(bytes);
  u.bytes = std::move(bytes);
  return u;
}

namespace {
model::LidarDecodeOptions lidar_options(const std::string& name, const ServerConfig& c) {
  model::LidarDecodeOptions o;
  o.max_points = static_cast<std::size_t>(c.max_lidar_points);
  o.field = name;
  return o;
}
// "pointcloud2" is not a byte format (the message is JSON): the callers look for it first.
model::LidarFormat format_from_name(const std::string& f, const std::string& name) {
  if (f == "xyz_f32" || f == "xyz" || f == "f32") return model::LidarFormat::kXyzF32;
  if (f == "xyzi_f32" || f == "xyzi") return model::LidarFormat::kXyziF32;
  if (f == "pcd") return model::LidarFormat::kPcd;
  if (f == "json") return model::LidarFormat::kJson;
  if (f.empty() || f == "auto") return model::LidarFormat::kAuto;
  bad_request(name + ".format: '" + f.substr(0, 40) + "' is not xyz_f32, xyzi_f32, pcd, json or pointcloud2");
}

// A ROS sensor_msgs/PointCloud2 message: {"format": "pointcloud2", ...}, or the message
// exactly as a ROS bridge serialises it (no "format"; "fields" and "point_step" tell).
bool is_pointcloud2(const nlohmann::json& v) {
  if (!v.is_object()) return false;
  if (const auto* f = field(v, "format")) return f->is_string() && f->get_ref<const std::string&>() == "pointcloud2";
  return v.contains("fields") && v.contains("point_step");
}

// The message's layout is checked before its data is decoded (a bad point_step is
// named without decoding megabytes of base64); the bytes are read in place.
model::PointCloud pointcloud2_from_json(const nlohmann::json& v, const std::string& name, const ServerConfig& c) {
  const auto opts = lidar_options(name, c);
  const auto layout = with_field(name, [&] { return model::pointcloud2_layout_from_json(v, opts); });
  const auto* d = field(v, "data");
  if (!d) bad_request(name + ".data: missing (the message's data bytes, base64)");
  if (!d->is_string()) bad_request(name + ".data: expected a base64 string, got " + std::string(d->type_name()));
  const std::string data = base64_decode(d->get_ref<const std::string&>(), name + ".data");
  return with_field(name, [&] { return model::decode_pointcloud2(layout, data, opts); });
}
}  // namespace

model::PointCloud lidar_from_json(const nlohmann::json& v, const std::string& name, const ServerConfig& c) {
  const auto opts = lidar_options(name, c);
  if (v.is_array()) return with_field(name, [&] { return model::decode_json_points(v, opts); });
  if (!v.is_object()) bad_request(name + ": expected an object {format, data} or {points}");
  if (const auto* pts = field(v, "points")) {
    if (!pts->is_array()) bad_request(name + ".points: expected an array of [x, y, z]");
    auto o = opts;
    o.field = name + ".points";
    return with_field(name, [&] { return model::decode_json_points(*pts, o); });
  }
  if (is_pointcloud2(v)) return pointcloud2_from_json(v, name, c);
  const auto fmt = format_from_name(str_field(v, "format", name + ".format", false, 32), name);
  const auto data = base64_decode(str_field(v, "data", name + ".data", true, std::string::npos), name + ".data");
  if (fmt == model::LidarFormat::kXyzF32 && data.size() % 12 != 0) {
    bad_request(name + ".data: expected float32 xyz triples, got " + std::to_string(data.size()) +
                " bytes (not a multiple of 12)");
  }
  return with_field(name, [&] { return model::decode_lidar(data, fmt, opts); });
}

model::PointCloud lidar_from_part(const FormPart& p, const std::string& format, const ServerConfig& c) {
  const bool pointcloud2 = format == "pointcloud2";
  auto fmt = pointcloud2 ? model::LidarFormat::kJson : format_from_name(format, "lidar");
  // No format named: a PCD header wins over the media type (curl -F lidar=@scan.pcd
  // sends application/octet-stream), then the media type, then kAuto's sniffing.
  if (fmt == model::LidarFormat::kAuto)
    fmt = model::looks_like_pcd(p.content) ? model::LidarFormat::kPcd
                                           : model::lidar_format_from_content_type(p.content_type);
  if (fmt == model::LidarFormat::kJson) {
    // Parsed here, within the request JSON limits: the part may be points or a message.
    const auto j = parse_request_json(p.content, "lidar");
    if (j.is_discarded())
      bad_request(pointcloud2 ? "lidar: not valid JSON (lidar_format pointcloud2 expects a sensor_msgs/PointCloud2 "
                                "message as JSON)"
                              : "lidar: not valid JSON");
    if (pointcloud2 || is_pointcloud2(j)) return pointcloud2_from_json(j, "lidar", c);
    const auto opts = lidar_options("lidar", c);
    return with_field("lidar", [&] { return model::decode_json_points(j, opts); });
  }
  if (fmt == model::LidarFormat::kXyzF32 && p.content.size() % 12 != 0) {
    bad_request("lidar: expected float32 xyz triples, got " + std::to_string(p.content.size()) +
                " bytes (not a multiple of 12)");
  }
  const auto opts = lidar_options("lidar", c);
  return with_field("lidar", [&] { return model::decode_lidar(p.content, fmt, opts); });
}

}  // namespace olivia::server
