// olivia::client::Api: one typed call per route of oliviad's REST API v1, on top of
// Client (retries, timeouts, token). Every call throws a ClientError subclass from
// olivia/client/errors.hpp when the server says no or cannot be reached.
//
//   olivia::client::Api api({.server = "http://10.0.0.5:8080", .token = "olv_..."});
//   PlanRequest req;
//   req.image = jpeg_bytes; req.lidar = Lidar::from_file("scan.pcd"); req.goal = {4, 0.5, 0};
//   auto plan = api.plan(req);            // plan.trajectories, plan.selected, plan.v, plan.omega
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "olivia/client/client.hpp"
#include "olivia/client/errors.hpp"
#include "olivia/client/types.hpp"

namespace olivia::client {

// An image to upload: its bytes, a name for multipart, optional robot id.
struct UploadImage {
  std::string bytes;
  std::string filename = "image";
  std::string robot_id;
};

class Api {
 public:
  explicit Api(ClientConfig config);
  Client& raw() { return client_; }

  // service
  nlohmann::json health();  // GET /healthz
  nlohmann::json ready();   // GET /readyz: throws OverloadedError while loading or draining
  nlohmann::json openapi(); // GET /v1/openapi.json

  // planning and embeddings (role robot)
  PlanResult plan(const PlanRequest& req);
  RetrieveResult retrieve(const std::string& image_bytes, int k);
  EmbedResult embed_images(const std::vector<std::string>& image_bytes);
  EmbedResult embed_texts(const std::vector<std::string>& texts);

  // images (role operator)
  Page<Image> list_images(const ListOptions& opt = {});
  std::vector<Image> upload_images(const std::vector<UploadImage>& images);
  Image get_image(std::int64_t id);
  std::string get_image_content(std::int64_t id);  // the stored bytes
  void delete_image(std::int64_t id);

  // captions (role operator)
  Caption add_caption(std::int64_t image_id, const std::string& long_text, const std::string& short_text,
                      const std::string& source);
  ImportResult import_captions(const std::string& jsonl);
  std::string export_captions(const ListOptions& opt = {});  // JSONL
  Page<Caption> list_captions(const ListOptions& opt = {});
  Caption get_caption(std::int64_t id);
  Caption patch_caption(std::int64_t id, const CaptionPatch& patch);
  Caption accept_caption(std::int64_t id);
  Caption reject_caption(std::int64_t id);
  nlohmann::json run_teacher(const nlohmann::json& params = nlohmann::json::object());
  nlohmann::json bank();
  Job rebuild_bank();

  // jobs (role operator)
  Job create_job(const std::string& kind, const nlohmann::json& params = nlohmann::json::object());
  Page<Job> list_jobs(const ListOptions& opt = {});
  Job get_job(std::int64_t id);
  Job cancel_job(std::int64_t id);
  // Follows GET /v1/jobs/{id}/events until the stream ends or on_event returns false.
  // Returns the job as last seen (fetched once more at the end).
  Job watch_job(std::int64_t id, const std::function<bool(const JobEvent&)>& on_event);

  // models (robot reads, operator activates)
  std::vector<Model> list_models();
  Model get_model(const std::string& version);
  Model activate_model(const std::string& version);

 private:
  Client client_;
};

// Parses text/event-stream incrementally: feed() chunks as they arrive, each complete
// event goes to the callback (which returns false to stop). Comments (": ping") are skipped.
class SseParser {
 public:
  struct Event {
    std::string event = "message", id, data;
  };
  using Callback = std::function<bool(const Event&)>;
  explicit SseParser(Callback cb) : cb_(std::move(cb)) {}
  bool feed(std::string_view chunk);  // false once the callback asked to stop
  bool finish();                      // dispatches a last event without a blank line

 private:
  bool line(std::string_view l);
  Callback cb_;
  std::string buf_;
  Event cur_;
  bool has_data_ = false;
};

JobEvent to_job_event(const SseParser::Event& e);

}  // namespace olivia::client
