// POST /v1/plan, /v1/retrieve, /v1/embed/image, /v1/embed/text (robot role).
#include <chrono>
#include <cmath>
#include <random>
#include <tuple>

#include "inputs.hpp"
#include "olivia/model/pipeline.hpp"
#include "olivia/server/log.hpp"
#include "olivia/server/metrics.hpp"
#include "olivia/server/plan_service.hpp"
#include "routes.hpp"

namespace olivia::server {

namespace {

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// One row of D_T as the plan's context and /v1/retrieve's results show it.
nlohmann::json bank_row_json(const model::TextBank& bank, int index, float similarity) {
  const auto i = static_cast<std::size_t>(index);
  const auto& meta = bank.meta(i);
  return {{"caption_id", meta.caption_id ? nlohmann::json(*meta.caption_id) : nlohmann::json()},
          {"bank_entry_id", meta.entry_id},
          {"caption", bank.caption(i)},
          {"similarity", similarity}};
}

struct GoalIn {
  std::array<float, 3> pose{0, 0, 0};
  bool has_phi = false;
};

GoalIn goal_from_json(const nlohmann::json& g) {
  GoalIn out;
  if (g.is_array()) {
    if (g.size() < 2 || g.size() > 3) bad_request("goal: expected [x, y] or [x, y, phi]");
    for (std::size_t i = 0; i < g.size(); ++i) {
      if (!g[i].is_number()) bad_request("goal[" + std::to_string(i) + "]: expected a number");
      const double d = g[i].get<double>();
      if (!std::isfinite(d) || std::abs(d) > 1e4) bad_request("goal[" + std::to_string(i) + "]: expected a finite number");
      out.pose[i] = static_cast<float>(d);
    }
    out.has_phi = g.size() == 3;
    // No heading asked for: the TPN sees the bearing, as in training (the expert's goals).
    if (!out.has_phi) out.pose[2] = std::atan2(out.pose[1], out.pose[0]);
    return out;
  }
  if (!g.is_object()) bad_request("goal: expected an object {x, y, phi}");
  const char* keys[3] = {"x", "y", "phi"};
  for (int i = 0; i < 3; ++i) {
    const double d = num_field(g, keys[i], std::string("goal.") + keys[i], i < 2, 0.0);
    if (std::abs(d) > 1e4) bad_request(std::string("goal.") + keys[i] + ": out of range (|value| <= 10000)");
    out.pose[static_cast<std::size_t>(i)] = static_cast<float>(d);
  }
  out.has_phi = field(g, "phi") != nullptr;
  if (!out.has_phi) out.pose[2] = std::atan2(out.pose[1], out.pose[0]);  // no heading asked: face the goal
  return out;
}

// The robot's odometry: {"v": m/s, "omega": rad/s} in the robot frame (REP 103: x
// forward, omega counter-clockwise). Values past any robot's reach are refused.
std::pair<double, double> velocity_from_json(const nlohmann::json& j) {
  if (!j.is_object()) bad_request("velocity: expected an object {v, omega}");
  const double v = num_field(j, "v", "velocity.v", true, 0.0);
  const double w = num_field(j, "omega", "velocity.omega", false, 0.0);
  if (std::abs(v) > 20) bad_request("velocity.v: out of range (|v| <= 20 m/s)");
  if (std::abs(w) > 20) bad_request("velocity.omega: out of range (|omega| <= 20 rad/s)");
  return {v, w};
}

struct PlanBody {
  ImageUpload image;
  model::PointCloud lidar;
  GoalIn goal;
  double v = 0, omega = 0;   // odometry
  std::optional<bool> shield;  // absent: the daemon's default (--shield)
  std::optional<std::string> robot_id;
  bool store = true;
};

std::string part_text(const Request& req, const char* name) {
  const auto* p = req.part(name);
  return p ? p->content : std::string();
}

PlanBody parse_plan(const Request& req, const ServerConfig& cfg, int model_image_size) {
  PlanBody b;
  if (req.is_multipart()) {
    const auto* img = req.part("image");
    if (!img) bad_request("image: missing (a multipart part named 'image')");
    b.image = decode_image_upload(img->content, "image", cfg, model_image_size);
    if (const auto* l = req.part("lidar")) b.lidar = lidar_from_part(*l, part_text(req, "lidar_format"), cfg);
    const auto goal = part_text(req, "goal");
    if (goal.empty()) bad_request("goal: missing (a part named 'goal' holding {\"x\", \"y\", \"phi\"})");
    auto gj = parse_request_json(goal, "goal");
    if (gj.is_discarded()) bad_request("goal: malformed JSON");
    b.goal = goal_from_json(gj);
    if (const auto* vp = req.part("velocity")) {
      const auto vj = parse_request_json(vp->content, "velocity");
      if (vj.is_discarded()) bad_request("velocity: malformed JSON");
      std::tie(b.v, b.omega) = velocity_from_json(vj);
    }
    if (const auto sh = part_text(req, "shield"); !sh.empty()) b.shield = !(sh == "false" || sh == "0");
    if (const auto* r = req.part("robot_id")) b.robot_id = r->content.substr(0, 128);
    const auto st = part_text(req, "store");
    b.store = !(st == "false" || st == "0");
    return b;
  }
  const auto j = json_body(req);
  b.image = decode_image_upload(base64_decode(str_field(j, "image", "image", true, std::string::npos), "image"),
                                "image", cfg, model_image_size);
  if (const auto* l = field(j, "lidar")) b.lidar = lidar_from_json(*l, "lidar", cfg);
  const auto* g = field(j, "goal");
  if (!g) bad_request("goal: missing (an object {x, y, phi})");
  b.goal = goal_from_json(*g);
  if (const auto* v = field(j, "velocity")) std::tie(b.v, b.omega) = velocity_from_json(*v);
  if (field(j, "shield")) b.shield = bool_field(j, "shield", "shield", true);
  if (field(j, "robot_id")) b.robot_id = str_field(j, "robot_id", "robot_id", false, 128);
  b.store = bool_field(j, "store", "store", true);
  return b;
}

nlohmann::json shield_json(const model::ShieldReport& s) {
  if (!s.enabled) return {{"enabled", false}};
  return {{"enabled", true},
          {"action", s.stop ? "stop" : s.replaced ? "replaced" : "none"},
          {"original", s.original},
          {"unsafe", s.unsafe}};
}

nlohmann::json vec_json(const model::RowVec& v) {
  nlohmann::json a = nlohmann::json::array();
  for (Eigen::Index i = 0; i < v.cols(); ++i) a.push_back(v(i));
  return a;
}

// What the handlers use: the plan service and the limits of the config; the stage
// timings go to the metrics.
struct PlanRoutes {
  PlanService& plans;
  const ServerConfig& config;
  Metrics& metrics;
};

// Every route that runs the encoders or the planner holds a slot of the admission gate
// while it computes (one per core), so embed and retrieve calls cannot take the CPU
// from plans around it.
Response gate_full(const PlanRoutes& r) {
  return error_response(429, "overloaded",
                        "plan queue is full (--plan-queue " + std::to_string(r.config.plan_queue_depth) +
                            "); retry shortly");
}

Response plan(PlanRoutes& r, Request& req) {
  const auto t_start = std::chrono::steady_clock::now();
  auto slot = r.plans.enter();
  if (!slot) return gate_full(r);
  const ServingModel& m = slot->model();
  auto t0 = std::chrono::steady_clock::now();
  PlanBody b = parse_plan(req, r.config, m.image_size());
  const double t_decode = ms_since(t0);
  PlanService::PlanQuery q;
  q.image = &b.image.rgb;
  q.lidar = &b.lidar;
  q.goal = b.goal.pose;
  q.goal_has_phi = b.goal.has_phi;
  q.v = b.v;
  q.omega = b.omega;
  q.shield = b.shield.value_or(r.config.shield);
  q.store = b.store;
  q.frame.sha256 = b.image.sha256;
  q.frame.mime = b.image.mime;
  q.frame.width = b.image.width;
  q.frame.height = b.image.height;
  q.frame.robot_id = b.robot_id;
  q.frame.bytes = std::move(b.image.bytes);
  const auto answer = with_field("image", [&] { return r.plans.plan(*slot, q); });
  if (!answer.finite) {
    // A robot gets an error it must handle, never a null or NaN command.
    log_error("plan produced non-finite numbers", {{"model_version", m.version}});
    return error_response(500, "internal", "the model produced a non-finite plan for this input; no command is given");
  }
  const auto& out = answer.result;
  nlohmann::json trajs = nlohmann::json::array();
  const double pose_dt = m.pipeline->config().tpn.dt;  // s between poses (pose j at t = j * dt)
  for (const auto& t : out.trajectories) {
    nlohmann::json poses = nlohmann::json::array();
    for (std::size_t j = 0; j < t.poses.size(); ++j) {
      const auto& p = t.poses[j];
      // x, y, phi, t (s; to the microsecond: the model's dt is a float)
      poses.push_back({p[0], p[1], p[2], std::round(static_cast<double>(j) * pose_dt * 1e6) / 1e6});
    }
    trajs.push_back({{"poses", poses}, {"score", t.probability}});
  }
  const nlohmann::json context =
      out.caption_index >= 0 ? bank_row_json(*m.bank, out.caption_index, out.caption_similarity) : nlohmann::json();
  const double total = ms_since(t_start);
  auto& mx = r.metrics;
  mx.observe_stage("decode", t_decode);
  // image_encoder: resizing the decoded frame and F_I (the pipeline times them apart).
  mx.observe_stage("image_encoder", out.timings.decode + out.timings.image_encoder);
  mx.observe_stage("retrieve", out.timings.retrieve);
  mx.observe_stage("tpn", out.timings.tpn);
  mx.observe_stage("tsm", out.timings.tsm);
  mx.observe_stage("total", total);
  return Response::json({{"model_version", m.version},
                         {"trajectories", trajs},
                         {"selected", out.selected},
                         {"control", {{"v", out.command.v}, {"omega", out.command.omega}}},
                         {"goal",
                          {{"distance", out.goal.distance},
                           {"bearing", out.goal.bearing},
                           {"mode", model::goal_mode_name(out.goal.mode)},
                           {"reached", out.goal.reached()}}},
                         {"shield", shield_json(out.shield)},
                         {"context", context},
                         {"image_id", answer.image_id ? nlohmann::json(*answer.image_id) : nlohmann::json()},
                         {"image_sha256", b.image.sha256},
                         {"buffer", answer.buffered},
                         {"lidar_points", b.lidar.size()},
                         {"timing_ms",
                          {{"decode", t_decode},
                           {"image_encoder", out.timings.decode + out.timings.image_encoder},
                           {"retrieve", out.timings.retrieve},
                           {"tpn", out.timings.tpn},
                           {"tsm", out.timings.tsm},
                           {"total", total}}}});
}

Response retrieve(PlanRoutes& r, Request& req) {
  auto slot = r.plans.enter();
  if (!slot) return gate_full(r);
  const ServingModel& m = slot->model();
  ImageUpload img;
  std::int64_t k = 5;
  if (req.is_multipart()) {
    const auto* p = req.part("image");
    if (!p) bad_request("image: missing (a multipart part named 'image')");
    img = decode_image_upload(p->content, "image", r.config, m.image_size());
    if (const auto* kp = req.part("k")) {
      nlohmann::json kj = parse_request_json(kp->content, "k");
      k = int_field(nlohmann::json{{"k", kj}}, "k", "k", true, 1, r.config.max_k);
    }
  } else {
    const auto j = json_body(req);
    img = decode_image_upload(base64_decode(str_field(j, "image", "image", true, std::string::npos), "image"),
                              "image", r.config, m.image_size());
    k = int_field(j, "k", "k", false, 1, r.config.max_k, 5);
  }
  const auto hits = with_field("image", [&] { return r.plans.retrieve(*slot, img.rgb, static_cast<int>(k)); });
  nlohmann::json results = nlohmann::json::array();
  for (const auto& h : hits) {
    results.push_back(bank_row_json(*m.bank, h.index, h.score));
  }
  return Response::json({{"model_version", m.version}, {"bank_size", m.bank->size()}, {"results", results}});
}

Response embed_image(PlanRoutes& r, Request& req) {
  auto slot = r.plans.enter();
  if (!slot) return gate_full(r);
  const ServingModel& m = slot->model();
  std::vector<std::string> blobs;
  if (req.is_multipart()) {
    for (const auto& p : req.parts) {
      if (p.name == "images" || p.name == "image" || p.name.rfind("images[", 0) == 0) blobs.push_back(p.content);
    }
  } else {
    const auto j = json_body(req);
    const auto* arr = field(j, "images");
    if (!arr) bad_request("images: missing (an array of base64 images)");
    if (!arr->is_array()) bad_request("images: expected an array of base64 strings");
    if (arr->size() > static_cast<std::size_t>(r.config.max_batch)) {
      throw HttpError(ErrorKind::kTooLarge, "images: more than --max-batch " + std::to_string(r.config.max_batch));
    }
    for (std::size_t i = 0; i < arr->size(); ++i) {
      const auto name = "images[" + std::to_string(i) + "]";
      if (!(*arr)[i].is_string()) bad_request(name + ": expected a base64 string");
      blobs.push_back(base64_decode((*arr)[i].get<std::string>(), name));
    }
  }
  if (blobs.empty()) bad_request("images: at least one image is needed");
  if (blobs.size() > static_cast<std::size_t>(r.config.max_batch)) {
    throw HttpError(ErrorKind::kTooLarge, "images: more than --max-batch " + std::to_string(r.config.max_batch));
  }
  nlohmann::json out = nlohmann::json::array();
  for (std::size_t i = 0; i < blobs.size(); ++i) {
    const auto name = "images[" + std::to_string(i) + "]";
    auto img = decode_image_upload(std::move(blobs[i]), name, r.config, m.image_size());
    out.push_back(vec_json(with_field(name, [&] { return r.plans.embed_image(*slot, img.rgb); })));
  }
  return Response::json({{"model_version", m.version}, {"dim", m.embed_dim()}, {"embeddings", out}});
}

Response embed_text(PlanRoutes& r, Request& req) {
  auto slot = r.plans.enter();
  if (!slot) return gate_full(r);
  const ServingModel& m = slot->model();
  const auto j = json_body(req);
  const auto max_batch = static_cast<std::size_t>(r.config.max_batch);
  model::Mat e;
  if (const auto* texts = field(j, "texts")) {
    if (!texts->is_array()) bad_request("texts: expected an array of strings");
    if (texts->empty()) bad_request("texts: at least one text is needed");
    if (texts->size() > max_batch) throw HttpError(ErrorKind::kTooLarge, "texts: more than --max-batch " + std::to_string(max_batch));
    std::vector<std::string> v;
    for (std::size_t i = 0; i < texts->size(); ++i) {
      if (!(*texts)[i].is_string()) bad_request("texts[" + std::to_string(i) + "]: expected a string");
      const auto& s = (*texts)[i].get_ref<const std::string&>();
      if (s.size() > 65536) bad_request("texts[" + std::to_string(i) + "]: longer than 65536 bytes");
      v.push_back(s);
    }
    e = r.plans.embed_texts(*slot, v);
  } else if (const auto* rows = field(j, "token_ids")) {
    if (!rows->is_array() || rows->empty()) bad_request("token_ids: expected a non-empty array of id arrays");
    if (rows->size() > max_batch) throw HttpError(ErrorKind::kTooLarge, "token_ids: more than --max-batch " + std::to_string(max_batch));
    const auto vocab = m.pipeline->clip().config().vocab_size;
    const int context = m.pipeline->text_context();
    std::vector<std::vector<std::int32_t>> ids;
    for (std::size_t r = 0; r < rows->size(); ++r) {
      const auto name = "token_ids[" + std::to_string(r) + "]";
      const auto& row = (*rows)[r];
      if (!row.is_array() || row.empty()) bad_request(name + ": expected a non-empty array of integers");
      if (row.size() > static_cast<std::size_t>(context)) {
        bad_request(name + ": longer than the context length " + std::to_string(context));
      }
      std::vector<std::int32_t> one;
      for (std::size_t i = 0; i < row.size(); ++i) {
        if (!row[i].is_number_integer()) bad_request(name + "[" + std::to_string(i) + "]: expected an integer");
        const auto v = row[i].get<std::int64_t>();
        if (v < 0 || v >= vocab) bad_request(name + "[" + std::to_string(i) + "]: outside the vocabulary [0, " + std::to_string(vocab) + ")");
        one.push_back(static_cast<std::int32_t>(v));
      }
      ids.push_back(std::move(one));
    }
    e = r.plans.embed_token_rows(*slot, ids);
  } else {
    bad_request("texts: missing (give \"texts\" or \"token_ids\")");
  }
  nlohmann::json out = nlohmann::json::array();
  for (Eigen::Index r = 0; r < e.rows(); ++r) out.push_back(vec_json(e.row(r)));
  return Response::json({{"model_version", m.version}, {"dim", m.embed_dim()}, {"embeddings", out}});
}

}  // namespace

void register_plan_routes(Router& router, PlanService& plans, const ServerConfig& config, Metrics& metrics) {
  const auto r = std::make_shared<PlanRoutes>(PlanRoutes{plans, config, metrics});
  add_route(router, r, "POST", "/v1/plan", Role::kRobot, "plan", plan);
  add_route(router, r, "POST", "/v1/retrieve", Role::kRobot, "retrieve", retrieve);
  add_route(router, r, "POST", "/v1/embed/image", Role::kRobot, "embed_image", embed_image);
  add_route(router, r, "POST", "/v1/embed/text", Role::kRobot, "embed_text", embed_text);
}

}  // namespace olivia::server
