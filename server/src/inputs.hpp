// Request parsing for the handlers: JSON bodies, typed fields, base64, paging, ids,
// images and LiDAR from JSON or multipart. Every failure throws HttpError with a
// message that starts with the field's name ("goal.x: expected a finite number").
#pragma once

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>

#include "olivia/base/base64.hpp"
#include "olivia/model/lidar_io.hpp"
#include "olivia/model/preprocess.hpp"
#include "olivia/server/config.hpp"
#include "olivia/server/http_types.hpp"
#include "olivia/store/database.hpp"

namespace olivia::server {

// The body as a JSON object. Accepts application/json only (charset and other parameters
// allowed): any other Content-Type, or none, gets 415 (curl -d needs -H 'Content-Type:
// application/json').
nlohmann::json json_body(const Request& req);
// Every JSON a request carries goes through here (bodies, parts, import lines): 400
// "<what>: nested deeper than 64 levels" past JsonLimits, else parse_json's value
// (discarded when malformed; the caller names that).
nlohmann::json parse_request_json(std::string_view text, const std::string& what);

const nlohmann::json* field(const nlohmann::json& obj, const char* key);  // nullptr when absent or null
std::string str_field(const nlohmann::json& obj, const char* key, const std::string& name, bool required,
                      std::size_t max_len = 1 << 20, const std::string& fallback = "");
double num_field(const nlohmann::json& obj, const char* key, const std::string& name, bool required,
                 double fallback = 0);
std::int64_t int_field(const nlohmann::json& obj, const char* key, const std::string& name, bool required,
                       std::int64_t lo, std::int64_t hi, std::int64_t fallback = 0);
bool bool_field(const nlohmann::json& obj, const char* key, const std::string& name, bool fallback);

// The bytes of a base64 string field (a data URL prefix allowed); 400 "<name>: not valid
// base64 (...)". Encoding is olivia_base's base64_encode.
std::string base64_decode(const std::string& in, const std::string& name);
using olivia::base64_encode;

store::Page page_from(const Request& req, int max_limit);
std::int64_t id_param(const Request& req, const char* name = "id");

// A decoded image upload: `rgb` is what the image encoder is fed (decoded at reduced size
// for a JPEG when model_image_size > 0, see model::decode_image_for_model); width and
// height are the original's, from its header (what is stored and reported).
struct ImageUpload {
  std::string bytes, sha256, mime;
  int width = 0, height = 0;
  model::RgbImage rgb;
};
model::ImageLimits image_limits(const ServerConfig& c);
// model_image_size: the serving model's input size N (its PreprocessConfig::image_size);
// 0 decodes at full size. Limits are checked on the original size before decoding.
ImageUpload decode_image_upload(std::string bytes, const std::string& name, const ServerConfig& c,
                                int model_image_size = 0);

// LiDAR from a JSON value: {"format": "xyz_f32"|"xyzi_f32"|"pcd"|"json", "data": base64},
// {"points": [[x,y,z], ...]}, a bare array of points, or a ROS sensor_msgs/PointCloud2
// message ({"format": "pointcloud2", "height", "width", "fields", "point_step", ...,
// "data": base64}; without "format" when it has "fields" and "point_step").
model::PointCloud lidar_from_json(const nlohmann::json& v, const std::string& name, const ServerConfig& c);
// LiDAR from a multipart part: the format from the "lidar_format" part (pointcloud2: the
// part is that JSON message), else a PCD header, else the part's content type, else
// sniffed. A JSON part holds points or a PointCloud2 message.
model::PointCloud lidar_from_part(const FormPart& p, const std::string& format, const ServerConfig& c);

// Runs fn, turning model/store errors into HttpErrors prefixed with the field name.
template <class F>
auto with_field(const std::string& name, F&& fn) -> decltype(fn()) {
  try {
    return fn();
  } catch (const HttpError&) {
    throw;
  } catch (const Error& e) {
    ErrorKind k = e.kind();
    if (k == ErrorKind::kCorrupt || k == ErrorKind::kIo || k == ErrorKind::kInternal) k = ErrorKind::kInvalidArgument;
    std::string msg = e.what();
    if (msg.rfind(name, 0) != 0) msg = name + ": " + msg;
    throw HttpError(k, msg);
  }
}

}  // namespace olivia::server
