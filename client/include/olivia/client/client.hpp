// olivia::client: a small typed client for oliviad's REST API v1.
// Retries on 429, 503 and connection failures with exponential backoff and equal jitter
// (honouring Retry-After as a floor), timeouts, bearer token. A POST is retried only
// when it carries an Idempotency-Key (the daemon then does its work once, however many
// tries arrive; such a POST is also retried on 409 idempotency_key_in_progress, until
// the first try's answer comes): the client gives every POST a fresh one unless told
// not to. GET, PATCH
// and DELETE are retried as they are (PATCH in this API sets fields to the values sent,
// so a repeat leaves the same result). httplib stays inside client/src.
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "olivia/base/error.hpp"

namespace olivia::client {

struct ClientConfig {
  std::string server = "http://127.0.0.1:8080";  // scheme://host:port
  std::string token;                              // bearer token, empty for none
  std::chrono::milliseconds connect_timeout{2000};
  std::chrono::milliseconds read_timeout{30000};
  int max_retries = 3;                            // on 429/503 and connection failures
  // Retry n (0 = the first) waits a random time in [d/2, d], d = min(max_backoff,
  // backoff * 2^n) (equal jitter: retries of many clients spread out, none comes back
  // at once); a Retry-After the server sent is a floor. See retry_wait().
  std::chrono::milliseconds backoff{100};
  std::chrono::milliseconds max_backoff{30000};   // cap on one wait, Retry-After included
  // POSTs carry a fresh Idempotency-Key (new_idempotency_key()) and are retried like
  // the other methods; false: POSTs carry none and are sent once.
  bool idempotency_keys = true;
  std::chrono::milliseconds stream_timeout{120000};  // longest silence on an SSE stream
};

// One part of a multipart/form-data body.
struct MultipartPart {
  std::string name, content, filename, content_type;
};

// A failed call: the HTTP status (0 when the server could not be reached), the API
// error type ("invalid_request", ...) and its message.
class ClientError : public Error {
 public:
  ClientError(int status, std::string type, const std::string& message);
  int status() const { return status_; }
  const std::string& type() const { return type_; }

 private:
  int status_;
  std::string type_;
};

struct Response {
  int status = 0;
  std::string content_type;
  std::string body;
  nlohmann::json json() const;  // parses body; throws ClientError on bad JSON
};

class Client {
 public:
  explicit Client(ClientConfig config);
  ~Client();
  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  // Raw calls: return any status; retry 429/503 and connection errors first.
  Response get(const std::string& path);
  Response post(const std::string& path, const std::string& body, const std::string& content_type);
  // The same with the caller's own Idempotency-Key (the same key for every try); ""
  // sends none, and then the POST is sent once, never retried.
  Response post(const std::string& path, const std::string& body, const std::string& content_type,
                const std::string& idempotency_key);
  Response patch(const std::string& path, const std::string& body, const std::string& content_type);
  Response del(const std::string& path);
  Response post_multipart(const std::string& path, const std::vector<MultipartPart>& parts);
  // Streams a GET (server-sent events): on_chunk gets the body as it arrives and returns
  // false to stop. Returns the status; a non-2xx answer's body is in *error_body.
  // Not retried once data has arrived.
  int get_stream(const std::string& path, const std::function<bool(std::string_view)>& on_chunk,
                 std::string* error_body);

  // JSON calls: throw ClientError on a non-2xx answer, return the parsed body.
  nlohmann::json get_json(const std::string& path);
  nlohmann::json post_json(const std::string& path, const nlohmann::json& body);
  nlohmann::json patch_json(const std::string& path, const nlohmann::json& body);

  const ClientConfig& config() const { return config_; }

 private:
  struct Impl;
  ClientConfig config_;
  std::unique_ptr<Impl> impl_;
};

// Throws the ClientError subclass (olivia/client/errors.hpp) built from an API error
// body when r is not 2xx.
void throw_if_error(const Response& r);

// A fresh Idempotency-Key: 128 random bits as 32 lower-case hex digits.
std::string new_idempotency_key();

// The wait before retry `attempt` (0 = the first retry): with d = min(max_backoff,
// backoff * 2^attempt), d/2 + u * d/2 for u in [0, 1) (equal jitter); at least
// `retry_after` when the server sent one; never more than max_backoff.
std::chrono::milliseconds retry_wait(const ClientConfig& cfg, int attempt,
                                     std::optional<std::chrono::milliseconds> retry_after, double u);

}  // namespace olivia::client
