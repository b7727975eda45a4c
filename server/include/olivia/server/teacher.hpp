// The teacher VLM (paper IV-A.2: GPT-4o captions the buffered frames): an adapter for
// any OpenAI-compatible chat-completions endpoint. It sends the image as a data URL
// with a prompt asking for the long and the short caption as a JSON object, and the
// daemon stores the answer as a pending caption with source "teacher:<model>".
#pragma once

#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "olivia/store/records.hpp"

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

// Captions images on a background thread, one at a time.
class TeacherQueue {
 public:
  // on_caption runs after each stored caption (its id).
  TeacherQueue(const Teacher& teacher, store::Database& db, const store::BlobStore& blobs,
               std::function<void(std::int64_t)> on_caption);
  ~TeacherQueue();
  // Queues image ids; returns how many were newly queued.
  std::size_t enqueue(const std::vector<std::int64_t>& image_ids);
  void stop();
  void flush();
  struct Counts {
    std::uint64_t captioned = 0, failed = 0;
    std::string last_error;
  };
  Counts counts() const;

 private:
  void loop();
  const Teacher& teacher_;
  store::Database& db_;
  const store::BlobStore& blobs_;
  std::function<void(std::int64_t)> on_caption_;
  mutable std::mutex mu_;
  std::condition_variable cv_, idle_cv_;
  std::deque<std::int64_t> queue_;
  bool busy_ = false, stopping_ = false;
  Counts counts_;
  std::thread worker_;
};

}  // namespace olivia::server
