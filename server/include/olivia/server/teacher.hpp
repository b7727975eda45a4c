// The teacher VLM (paper IV-A.2: GPT-4o captions the buffered frames): an adapter for
// any OpenAI-compatible chat-completions endpoint. It sends the image as a data URL
// with a prompt asking for the long and the short caption as a JSON object, and the
// daemon stores the answer as a pending caption with source "teacher:<model>".
#pragma once

#include <atomic>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "olivia/server/jobs.hpp"
#include "olivia/store/blobs.hpp"
#include "olivia/store/database.hpp"

namespace olivia::server {

// A minimal HTTP client (implemented beside the server in http_server.cpp, the only
// file that includes httplib). url = http(s)://host[:port]/path.
struct HttpClientResult {
  int status = 0;      // 0 when no answer came
  std::string body;
  std::string error;   // transport error, when status == 0
};
HttpClientResult http_post_json(const std::string& url, const std::string& body,
                                const std::vector<std::pair<std::string, std::string>>& headers, int timeout_s);

struct TeacherConfig {
  std::string url;      // the chat-completions endpoint (…/v1/chat/completions)
  std::string model = "gpt-4o";
  std::string api_key;  // read from the --teacher-key-env variable; may be empty
  std::string prompt;   // system prompt; default_teacher_prompt() when empty
  int timeout_s = 60;
};
const std::string& default_teacher_prompt();

struct TeacherCaption {
  std::string long_text, short_text;
};

class Teacher {
 public:
  explicit Teacher(TeacherConfig c);
  // Throws olivia::Error (kUnavailable for transport / HTTP errors, kInvalidArgument
  // when the answer has no usable captions).
  TeacherCaption caption(const std::string& image_bytes, const std::string& mime) const;
  std::string source() const { return "teacher:" + config_.model; }
  // The request body (exposed for tests).
  std::string request_body(const std::string& image_bytes, const std::string& mime) const;
  // Parses a chat-completions answer into the two captions.
  static TeacherCaption parse_answer(const std::string& body);
  const TeacherConfig& config() const { return config_; }

 private:
  TeacherConfig config_;
};

// The params of a teacher_run job, from a request's {"image_ids": [...]} or {"limit": N}
// (the oldest buffered images without a live caption; `default_limit` when neither is
// given). The images are chosen when the job is created, so its total is fixed and a
// restart resumes the same set. Throws HttpError: 400 for bad input, 404 for an unknown
// image id.
nlohmann::json teacher_run_params(store::Database& db, const nlohmann::json& request, std::int64_t default_limit);

// The teacher_run job (a kind of the job system, jobs.hpp): captions the job's images
// one at a time, each stored as a pending caption with source "teacher:<model>".
// Progress is images done / total (step = images done); a cancel or the daemon's stop
// is honoured between two images. An image that already holds a live (not rejected)
// caption from this teacher is skipped, so a job resumed after a restart does not send
// again what it captioned before. An image that fails is counted and the job goes on;
// the job fails only when images failed and none was captioned, now or before.
class TeacherJob {
 public:
  // on_caption runs after each stored caption (its id).
  TeacherJob(const Teacher& teacher, store::Database& db, const store::BlobStore& blobs,
             std::function<void(std::int64_t)> on_caption);
  // The job handler: returns the job's metrics.
  nlohmann::json run(JobContext& ctx);
  struct Counts {
    std::uint64_t captioned = 0, failed = 0;
  };
  Counts counts() const { return {captioned_.load(), failed_.load()}; }
  const Teacher& teacher() const { return teacher_; }

 private:
  const Teacher& teacher_;
  store::Database& db_;
  const store::BlobStore& blobs_;
  std::function<void(std::int64_t)> on_caption_;
  std::atomic<std::uint64_t> captioned_{0}, failed_{0};
};

}  // namespace olivia::server
