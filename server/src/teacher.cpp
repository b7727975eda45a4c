#include "olivia/server/teacher.hpp"

#include <algorithm>
#include <nlohmann/json.hpp>

#include "inputs.hpp"
#include "olivia/server/log.hpp"
#include "olivia/store/audit.hpp"
#include "olivia/store/captions.hpp"
#include "olivia/store/images.hpp"
#include "olivia/store/storage.hpp"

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

// ---- the teacher_run job -------------------------------------------------------------

nlohmann::json teacher_run_params(store::Database& db, const nlohmann::json& j, std::int64_t default_limit) {
  if (!j.is_object()) bad_request("body: expected a JSON object");
  nlohmann::json ids = nlohmann::json::array();
  if (const auto* arr = field(j, "image_ids")) {
    if (!arr->is_array()) bad_request("image_ids: expected an array of integers");
    if (arr->size() > 10000) bad_request("image_ids: more than 10000 images");
    for (std::size_t i = 0; i < arr->size(); ++i) {
      if (!(*arr)[i].is_number_integer()) bad_request("image_ids[" + std::to_string(i) + "]: expected an integer");
    }
    db.read([&](store::Reader& c) {
      for (const auto& v : *arr) {
        const auto id = v.get<std::int64_t>();
        if (!store::get_image(c, id)) throw HttpError(ErrorKind::kNotFound, "image " + std::to_string(id) + " does not exist");
        if (std::find(ids.begin(), ids.end(), nlohmann::json(id)) == ids.end()) ids.push_back(id);
      }
    });
  } else {
    const auto limit = int_field(j, "limit", "limit", false, 1, 10000, std::clamp<std::int64_t>(default_limit, 1, 10000));
    for (auto id : db.read([&](store::Reader& r) { return store::uncaptioned_images(r, static_cast<int>(limit)); })) {
      ids.push_back(id);
    }
  }
  return {{"image_ids", ids}};
}

TeacherJob::TeacherJob(const Teacher& teacher, store::Database& db, const store::BlobStore& blobs,
                       std::function<void(std::int64_t)> on_caption)
    : teacher_(teacher), db_(db), blobs_(blobs), on_caption_(std::move(on_caption)) {}

nlohmann::json TeacherJob::run(JobContext& ctx) {
  std::vector<std::int64_t> ids;
  if (const auto* arr = field(ctx.job().params, "image_ids"); arr && arr->is_array()) {
    for (const auto& v : *arr) {
      if (v.is_number_integer()) ids.push_back(v.get<std::int64_t>());
    }
  }
  const std::string source = teacher_.source();
  const auto total = static_cast<std::int64_t>(ids.size());
  std::int64_t captioned = 0, skipped = 0, missing = 0, failed = 0;
  nlohmann::json caption_ids = nlohmann::json::array();
  std::string last_error;
  ctx.step(0, 0);
  for (std::int64_t i = 0; i < total; ++i) {
    const auto id = ids[static_cast<std::size_t>(i)];
    try {
      std::optional<store::ImageRecord> img;
      bool done_before = false;
      db_.read([&](store::Reader& c) {
        img = store::get_image(c, id);
        done_before = store::has_live_caption_from(c, id, source);
      });
      if (!img) {
        ++missing;  // deleted since the job was queued
      } else if (done_before) {
        ++skipped;
      } else {
        const auto cap = teacher_.caption(blobs_.get(img->sha256), img->mime);
        const auto caption_id = db_.write([&](store::Writer& c) {
          if (!store::get_image(c, id)) return std::int64_t{0};  // deleted while the teacher answered
          auto rec = store::insert_caption(c, id, cap.long_text, cap.short_text, source, store::CaptionStatus::kPending, source);
          store::audit(c, source, "caption.create", "caption:" + std::to_string(rec.id),
                       {{"image_id", id}, {"status", "pending"}, {"job", ctx.job().id}});
          return rec.id;
        });
        if (caption_id == 0) {
          ++missing;
        } else {
          ++captioned;
          ++captioned_;
          caption_ids.push_back(caption_id);
          if (on_caption_) on_caption_(caption_id);
        }
      }
    } catch (const store::StorageFullError&) {
      throw;  // every later image would fail the same way: the job fails, naming the disk
    } catch (const std::exception& e) {
      ++failed;
      ++failed_;
      last_error = e.what();
      log_warn("teacher could not caption an image", {{"image_id", id}, {"job", ctx.job().id}, {"detail", last_error}});
    }
    ctx.step(static_cast<double>(i + 1) / static_cast<double>(total), i + 1);
  }
  nlohmann::json metrics = {{"source", source},  {"images", total},   {"captioned", captioned},
                            {"skipped", skipped}, {"missing", missing}, {"failed", failed},
                            {"caption_ids", caption_ids}};
  if (!last_error.empty()) metrics["last_error"] = last_error.substr(0, 500);
  if (failed > 0 && captioned + skipped == 0) {
    throw Error(ErrorKind::kUnavailable, "the teacher captioned none of " + std::to_string(failed) +
                                             " image(s); last error: " + last_error.substr(0, 500));
  }
  return metrics;
}

}  // namespace olivia::server
