// Typed requests and results of oliviad's REST API v1 (../shared/design/API.md).
// Each result keeps the answer it was parsed from in `raw`, so fields the daemon adds
// later stay reachable (and `olivia ... --json` prints them) without a client change.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace olivia::client {

// ---- planning ---------------------------------------------------------------------

struct Goal {
  double x = 0, y = 0, phi = 0;  // robot frame, metres and radians (REP 103)
  bool has_phi = true;           // false: any heading at the goal (phi is not sent)
};

// The robot's odometry: linear and angular velocity in the robot frame (REP 103).
struct Velocity {
  double v = 0, omega = 0;  // m/s, rad/s
};

// LiDAR in one of the accepted forms: points, or encoded bytes ("xyz_f32" | "pcd").
struct Lidar {
  std::vector<std::array<float, 3>> points;  // used when `data` is empty
  std::string format;                        // "xyz_f32" or "pcd" with `data`
  std::string data;                          // raw bytes (base64-encoded on the wire)
  static Lidar from_points(std::vector<std::array<float, 3>> p);
  static Lidar from_bytes(std::string format, std::string bytes);
  // A file: ".pcd" -> pcd, ".json" -> {"points": ...} or [[x,y,z],...], else float32 xyz triples.
  static Lidar from_file(const std::string& path);
  nlohmann::json to_json() const;
};

struct PlanRequest {
  std::string image;  // JPEG or PNG bytes
  Lidar lidar;
  Goal goal;
  std::string robot_id;  // optional
  bool store = true;     // keep the frame in the LLU buffer
  std::optional<Velocity> velocity;  // the robot's odometry; absent: at rest
  std::optional<bool> shield;        // absent: the daemon's default (--shield, on)
  nlohmann::json to_json() const;
};

struct Trajectory {
  std::vector<std::array<double, 3>> poses;  // 11 x (x, y, phi)
  std::vector<double> times;                 // t (s) of each pose, from the plan's time
  double score = 0;
};

struct PlanGoal {
  double distance = 0, bearing = 0;
  std::string mode;  // track | turn_to_goal | align | reached
  bool reached = false;
};

struct PlanShield {
  bool enabled = false;
  std::string action;  // none | replaced | stop
  int original = -1;   // the TSM's choice before the shield
};

struct PlanContext {
  std::optional<std::int64_t> caption_id;
  std::string caption;
  double similarity = 0;
};

struct PlanResult {
  std::string model_version;
  std::vector<Trajectory> trajectories;  // K = 5
  int selected = -1;
  double v = 0, omega = 0;  // the velocity command
  PlanGoal goal;
  PlanShield shield;
  PlanContext context;
  std::optional<std::int64_t> image_id;  // when the frame was buffered
  std::map<std::string, double> timing_ms;
  nlohmann::json raw;
  static PlanResult from_json(const nlohmann::json& j);
};

struct RetrievedCaption {
  std::optional<std::int64_t> caption_id;
  std::string caption;
  double similarity = 0;
};

struct RetrieveResult {
  std::string model_version;
  std::vector<RetrievedCaption> results;
  nlohmann::json raw;
  static RetrieveResult from_json(const nlohmann::json& j);
};

struct EmbedResult {
  std::string model_version;
  std::vector<std::vector<float>> embeddings;  // L2-normalised, one per input
  nlohmann::json raw;
  static EmbedResult from_json(const nlohmann::json& j);
};

// ---- curation ---------------------------------------------------------------------

struct Image {
  std::int64_t id = 0;
  std::string sha256, mime, status, origin, created_at;
  std::optional<std::string> robot_id;
  int width = 0, height = 0;
  std::int64_t bytes = 0;
  bool created = false;  // upload answers: false when the bytes were already stored
  nlohmann::json raw;
  static Image from_json(const nlohmann::json& j);
};

struct CaptionRevision {
  int revision = 0;
  std::string long_text, short_text, status, editor, at;
};

struct Caption {
  std::int64_t id = 0, image_id = 0;
  std::string long_text, short_text, source, status;  // status: pending, accepted, rejected
  std::optional<std::string> reviewer;
  int revision = 1;
  std::string created_at, updated_at;
  std::vector<CaptionRevision> revisions;  // GET /v1/captions/{id} only
  nlohmann::json raw;
  static Caption from_json(const nlohmann::json& j);
};

// A PATCH /v1/captions/{id}: accept, reject, or edit (a new revision).
struct CaptionPatch {
  std::optional<std::string> status;  // "accepted" or "rejected"
  std::optional<std::string> long_text, short_text;
  nlohmann::json to_json() const;
};

struct ImportLine {
  int line = 0;
  // The caption's status as the server reports it (pending, accepted, rejected);
  // a failed line has `error` set.
  std::string status;
  std::optional<std::int64_t> caption_id;
  std::string error;
  nlohmann::json raw;
};

struct ImportResult {
  std::vector<ImportLine> lines;
  int ok = 0, failed = 0;
  nlohmann::json raw;
  static ImportResult from_json(const nlohmann::json& j);
};

// ---- jobs and models ----------------------------------------------------------------

struct Job {
  std::int64_t id = 0;
  std::string kind, state;  // queued, running, succeeded, failed, cancelled
  double progress = 0;      // 0..1
  std::int64_t step = 0;
  std::optional<double> loss;
  nlohmann::json params, metrics;
  std::optional<std::string> error;
  std::string created_at;
  nlohmann::json raw;
  bool finished() const { return state == "succeeded" || state == "failed" || state == "cancelled"; }
  static Job from_json(const nlohmann::json& j);
};

// One server-sent event of GET /v1/jobs/{id}/events.
struct JobEvent {
  std::string event;  // the SSE event name ("message" when none was sent)
  std::string id;
  nlohmann::json data;  // parsed data (a string when it was not JSON)
  std::optional<Job> job;  // when data describes the job (has "state" or "progress")
};

struct Model {
  std::string version;
  std::optional<std::string> parent;
  bool active = false;
  nlohmann::json card, metrics;
  std::string created_at;
  nlohmann::json raw;
  static Model from_json(const nlohmann::json& j);
};

// A page of a list route: the items and the cursor of the next page ("" at the end).
template <class T>
struct Page {
  std::vector<T> items;
  std::string next_cursor;
  nlohmann::json raw;
};

struct ListOptions {
  int limit = 0;        // 0 = the server's default
  std::string cursor;   // from the previous page
  std::map<std::string, std::string> filters;  // status=, robot_id=, source=, kind=, state=
  std::string query() const;  // "?limit=..&status=.." (URL-encoded), "" when empty
};

// Base64 (RFC 4648, with padding), used for binary inputs in JSON bodies: olivia_base's
// (olivia/base/base64.hpp, the daemon's decoder too); decoding throws InvalidRequestError
// on bad input.
std::string base64_encode(const std::string& bytes);
std::string base64_decode(const std::string& text);

std::string url_encode(const std::string& s);
std::string read_file_bytes(const std::string& path);  // throws olivia::IoError (kind kIo, the errno)

}  // namespace olivia::client
