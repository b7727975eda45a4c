// olivia::client: a small typed client for oliviad's REST API v1.
// Retries with exponential backoff on 429 and 503 (honouring Retry-After), timeouts,
// bearer token. httplib stays inside client/src.
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "olivia/model/error.hpp"

namespace olivia::client {

struct ClientConfig {
  std::string server = "http://127.0.0.1:8080";  // scheme://host:port
  std::string token;                              // bearer token, empty for none
  std::chrono::milliseconds connect_timeout{2000};
  std::chrono::milliseconds read_timeout{30000};
  int max_retries = 3;                            // on 429/503 and connection failures
  std::chrono::milliseconds backoff{100};         // doubled each retry; Retry-After wins when longer
  std::chrono::milliseconds max_backoff{30000};   // cap on one wait, Retry-After included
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

}  // namespace olivia::client
