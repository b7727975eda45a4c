#include "olivia/server/teacher.hpp"

#include <nlohmann/json.hpp>

#include "inputs.hpp"
#include "olivia/server/log.hpp"

namespace olivia::server {

const std::string& default_teacher_prompt() {
  static const std::string p =
      "You caption first-person camera frames of a mobile service robot for social navigation. "
      "Answer with a JSON object only: {\"long\": \"...\", \"short\": \"...\"}. "
      "\"long\": a detailed paragraph describing the social scenario, the people (clothing colours, "
      "positions relative to the robot, motion, groups, mobility aids), objects, signs and floor "
      "markings, and the high-level navigation action the robot should take following North American "
      "social norms (keep right, pass groups around, yield, slow down at blind corners). "
      "\"short\": one sentence with the scenario and the navigation action.";
  return p;
}

Teacher::Teacher(TeacherConfig c) : config_(std::move(c)) {
  if (config_.prompt.empty()) config_.prompt = default_teacher_prompt();
}

std::string Teacher::request_body(const std::string& image_bytes, const std::string& mime) const {
  nlohmann::json body = {
      {"model", config_.model},
      {"temperature", 0.2},
      {"response_format", {{"type", "json_object"}}},
      {"messages",
       {{{"role", "system"}, {"content", config_.prompt}},
        {{"role", "user"},
         {"content",
          {{{"type", "text"}, {"text", "Caption this frame. Reply with the JSON object only."}},
           {{"type", "image_url"},
            {"image_url", {{"url", "data:" + mime + ";base64," + base64_encode(image_bytes)}}}}}}}}}};
  return body.dump();
}

TeacherCaption Teacher::parse_answer(const std::string& body) {
  auto j = nlohmann::json::parse(body, nullptr, false);
  if (!j.is_object()) throw Error(ErrorKind::kInvalidArgument, "teacher: the answer is not JSON");
  const auto* choices = field(j, "choices");
  if (!choices || !choices->is_array() || choices->empty() || !(*choices)[0].is_object()) {
    throw Error(ErrorKind::kInvalidArgument, "teacher: the answer has no choices");
  }
  const auto& msg = (*choices)[0].value("message", nlohmann::json::object());
  if (!msg.is_object() || !msg.contains("content") || !msg["content"].is_string()) {
    throw Error(ErrorKind::kInvalidArgument, "teacher: choices[0].message.content is not a string");
  }
  std::string content = msg["content"].get<std::string>();
  // Models sometimes wrap JSON in a ```json fence: take the outermost braces.
  const auto a = content.find('{');
  const auto b = content.rfind('}');
  if (a == std::string::npos || b == std::string::npos || b < a) {
    throw Error(ErrorKind::kInvalidArgument, "teacher: the message holds no JSON object");
  }
  auto cj = nlohmann::json::parse(content.substr(a, b - a + 1), nullptr, false);
  if (!cj.is_object()) throw Error(ErrorKind::kInvalidArgument, "teacher: the message's JSON is malformed");
  auto pick = [&](std::initializer_list<const char*> keys) -> std::string {
    for (const char* k : keys) {
      if (cj.contains(k) && cj[k].is_string() && !cj[k].get<std::string>().empty()) return cj[k].get<std::string>();
    }
    return "";
  };
  TeacherCaption c{pick({"long", "long_caption", "caption_long", "T_l"}),
                   pick({"short", "short_caption", "caption_short", "T_s"})};
  if (c.long_text.empty() || c.short_text.empty()) {
    throw Error(ErrorKind::kInvalidArgument, "teacher: the JSON lacks a non-empty \"long\" and \"short\"");
  }
  if (c.long_text.size() > 8192 || c.short_text.size() > 2048) {
    throw Error(ErrorKind::kInvalidArgument, "teacher: captions are too long");
  }
  return c;
}

TeacherCaption Teacher::caption(const std::string& image_bytes, const std::string& mime) const {
  std::vector<std::pair<std::string, std::string>> headers;
  if (!config_.api_key.empty()) headers.emplace_back("Authorization", "Bearer " + config_.api_key);
  auto r = http_post_json(config_.url, request_body(image_bytes, mime), headers, config_.timeout_s);
  if (r.status == 0) throw Error(ErrorKind::kUnavailable, "teacher: no answer from " + config_.url + ": " + r.error);
  if (r.status != 200) {
    throw Error(ErrorKind::kUnavailable, "teacher: HTTP " + std::to_string(r.status) + " from " + config_.url);
  }
  return parse_answer(r.body);
}

// ---- TeacherQueue -------------------------------------------------------------------

TeacherQueue::TeacherQueue(const Teacher& teacher, store::Database& db, const store::BlobStore& blobs,
                           std::function<void(std::int64_t)> on_caption)
    : teacher_(teacher), db_(db), blobs_(blobs), on_caption_(std::move(on_caption)) {
  worker_ = std::thread([this] { loop(); });
}

TeacherQueue::~TeacherQueue() { stop(); }

std::size_t TeacherQueue::enqueue(const std::vector<std::int64_t>& ids) {
  std::size_t n = 0;
  {
    std::lock_guard lock(mu_);
    for (auto id : ids) {
      if (std::find(queue_.begin(), queue_.end(), id) != queue_.end()) continue;
      queue_.push_back(id);
      ++n;
    }
  }
  cv_.notify_one();
  return n;
}

void TeacherQueue::stop() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (worker_.joinable()) worker_.join();
}

void TeacherQueue::flush() {
  std::unique_lock lock(mu_);
  idle_cv_.wait(lock, [&] { return (queue_.empty() && !busy_) || stopping_; });
}

TeacherQueue::Counts TeacherQueue::counts() const {
  std::lock_guard lock(mu_);
  return counts_;
}

void TeacherQueue::loop() {
  for (;;) {
    std::int64_t id;
    {
      std::unique_lock lock(mu_);
      cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (stopping_) {
        idle_cv_.notify_all();
        return;
      }
      id = queue_.front();
      queue_.pop_front();
      busy_ = true;
    }
    std::optional<std::int64_t> caption_id;
    std::string error;
    try {
      auto img = db_.read([&](store::Connection& c) { return store::get_image(c, id); });
      if (!img) throw Error(ErrorKind::kNotFound, "image " + std::to_string(id) + " is gone");
      auto cap = teacher_.caption(blobs_.get(img->sha256), img->mime);
      caption_id = db_.write([&](store::Connection& c) {
        if (auto existing = store::find_caption(c, id, cap.long_text, cap.short_text, teacher_.source())) {
          return existing->id;
        }
        auto rec = store::insert_caption(c, id, cap.long_text, cap.short_text, teacher_.source(), "pending",
                                         teacher_.source());
        store::audit(c, teacher_.source(), "caption.create", "caption:" + std::to_string(rec.id),
                     {{"image_id", id}, {"status", "pending"}});
        return rec.id;
      });
    } catch (const std::exception& e) {
      error = e.what();
      log_warn("teacher could not caption an image", {{"image_id", id}, {"detail", error}});
    }
    if (caption_id && on_caption_) on_caption_(*caption_id);
    std::lock_guard lock(mu_);
    if (caption_id) {
      ++counts_.captioned;
    } else {
      ++counts_.failed;
      counts_.last_error = error;
    }
    busy_ = false;
    if (queue_.empty()) idle_cv_.notify_all();
  }
}

}  // namespace olivia::server
