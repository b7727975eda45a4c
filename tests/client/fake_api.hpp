// An in-memory stand-in for oliviad's v1 routes (API.md shapes, store to_json field
// names), run on an ephemeral port in a thread. Used where the real daemon has no
// route yet, and to script failures (429/503, slow answers) the daemon cannot be
// made to produce on demand. Every request is recorded for assertions.
#pragma once

#include <httplib.h>

#include <atomic>
#include <map>
#include <mutex>
#include <sstream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

namespace olivia::test {

class FakeApi {
 public:
  using json = nlohmann::json;
  struct Seen {
    std::string method, path, body, authorization, content_type;
  };

  FakeApi() {
    seed();
    routes();
    port_ = svr_.bind_to_any_port("127.0.0.1");
    thread_ = std::thread([this] { svr_.listen_after_bind(); });
    while (!svr_.is_running()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ~FakeApi() {
    svr_.stop();
    thread_.join();
  }
  int port() const { return port_; }
  std::string url() const { return "http://127.0.0.1:" + std::to_string(port_); }
  httplib::Server& server() { return svr_; }

  std::vector<Seen> seen() {
    std::lock_guard<std::mutex> l(mu_);
    return seen_;
  }
  json caption(int id) {
    std::lock_guard<std::mutex> l(mu_);
    return captions_.at(id);
  }
  std::string required_token;  // when set, other tokens get 401

 private:
  static void send(httplib::Response& res, int status, const json& j) {
    res.status = status;
    res.set_content(j.dump(), "application/json");
  }
  static void error(httplib::Response& res, int status, const std::string& type, const std::string& msg) {
    send(res, status, {{"error", {{"code", status}, {"type", type}, {"message", msg}}}});
  }

  void seed() {
    images_[1] = {{"id", 1}, {"sha256", std::string(64, 'a')}, {"mime", "image/png"}, {"width", 64},
                  {"height", 48}, {"bytes", 100}, {"robot_id", "jackal-3"}, {"origin", "plan"},
                  {"status", "captioned"}, {"created_at", "2026-12-13T10:00:00Z"}};
    images_[2] = images_[1];
    images_[2]["id"] = 2;
    images_[2]["status"] = "buffered";
    images_[2]["sha256"] = std::string(64, 'b');
    for (int id : {1, 2, 3}) {
      captions_[id] = {{"id", id}, {"image_id", id == 3 ? 2 : 1}, {"long", "Two people walk towards the robot in a narrow hallway " + std::to_string(id)},
                       {"short", "keep right"}, {"source", "teacher:gpt-4o"}, {"status", "pending"},
                       {"reviewer", nullptr}, {"revision", 1}, {"created_at", "t"}, {"updated_at", "t"}};
    }
    models_ = json::array({{{"version", "v0001"}, {"parent", nullptr}, {"active", true}, {"card", json::object()},
                            {"metrics", {{"retrieval_top1", 0.61}}}, {"created_at", "t1"}},
                           {{"version", "v0002"}, {"parent", "v0001"}, {"active", false}, {"card", json::object()},
                            {"metrics", {{"retrieval_top1", 0.67}}}, {"created_at", "t2"}}});
  }

  json job_json(int id, double fraction, const std::string& state) {
    return {{"id", id}, {"kind", "llu_update"}, {"state", state}, {"params", json::object()},
            {"progress", {{"fraction", fraction}, {"step", static_cast<int>(fraction * 100)}, {"loss", 1.0 - fraction}}},
            {"metrics", json::object()}, {"error", nullptr}, {"created_at", "t"}};
  }

  // Bodies are read after pre-routing: handlers that tests inspect record theirs.
  void note_body(const httplib::Request& req) {
    std::lock_guard<std::mutex> l(mu_);
    if (!seen_.empty()) seen_.back().body = req.body;
  }

  void routes() {
    svr_.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
      {
        std::lock_guard<std::mutex> l(mu_);
        seen_.push_back({req.method, req.path, req.body, req.get_header_value("Authorization"),
                         req.get_header_value("Content-Type")});
      }
      if (!required_token.empty() && req.get_header_value("Authorization") != "Bearer " + required_token) {
        error(res, 401, "unauthorized", "missing or unknown token");
        return httplib::Server::HandlerResponse::Handled;
      }
      return httplib::Server::HandlerResponse::Unhandled;
    });
    svr_.Get("/healthz", [](const httplib::Request&, httplib::Response& res) { send(res, 200, {{"status", "ok"}}); });
    svr_.Post("/v1/plan", [this](const httplib::Request& req, httplib::Response& res) {
      note_body(req);
      json b = json::parse(req.body, nullptr, false);
      if (b.is_discarded() || !b.contains("image") || !b.contains("goal")) {
        return error(res, 400, "invalid_request", "image: missing");
      }
      json trajs = json::array();
      for (int k = 0; k < 5; ++k) {
        json poses = json::array();
        for (int i = 0; i <= 10; ++i) poses.push_back({0.4 * i, 0.05 * k * i, 0.0});
        trajs.push_back({{"poses", poses}, {"score", k == 2 ? 0.71 : 0.07}});
      }
      send(res, 200, {{"model_version", "v0001"}, {"trajectories", trajs}, {"selected", 2},
                      {"control", {{"v", 0.42}, {"omega", -0.1}}},
                      {"context", {{"caption_id", 3}, {"caption", "keep right"}, {"similarity", 0.83}}},
                      {"image_id", 5521}, {"echo_goal", b["goal"]}, {"echo_lidar", b["lidar"]},
                      {"timing_ms", {{"total", 5.0}}}});
    });
    svr_.Post("/v1/retrieve", [](const httplib::Request& req, httplib::Response& res) {
      int k = json::parse(req.body).value("k", 5);
      json r = json::array();
      for (int i = 0; i < k; ++i) {
        std::string text = "c";
        text += std::to_string(i);
        r.push_back({{"caption_id", i + 1}, {"caption", text}, {"similarity", 0.9 - 0.1 * i}});
      }
      send(res, 200, {{"model_version", "v0001"}, {"results", r}});
    });
    svr_.Get("/v1/images", [this](const httplib::Request& req, httplib::Response& res) {
      std::lock_guard<std::mutex> l(mu_);
      json list = json::array();
      for (auto& [id, im] : images_) {
        if (req.has_param("status") && im["status"] != req.get_param_value("status")) continue;
        list.push_back(im);
      }
      send(res, 200, {{"images", list}, {"next_cursor", nullptr}});
    });
    svr_.Post("/v1/images", [this](const httplib::Request& req, httplib::Response& res) {
      std::lock_guard<std::mutex> l(mu_);
      json out = json::array();
      auto range = req.files.equal_range("image");
      if (range.first == range.second) return error(res, 400, "invalid_request", "no image part");
      for (auto it = range.first; it != range.second; ++it) {
        const auto& f = it->second;
        int id = static_cast<int>(images_.size()) + 1;
        images_[id] = {{"id", id}, {"sha256", std::string(64, 'c')}, {"mime", f.content_type}, {"width", 2},
                       {"height", 2}, {"bytes", f.content.size()}, {"robot_id", req.has_file("robot_id") ? json(req.get_file_value("robot_id").content) : json()},
                       {"origin", "upload"}, {"status", "buffered"}, {"created_at", "t"}, {"created", true},
                       {"filename", f.filename}};
        out.push_back(images_[id]);
      }
      send(res, 201, {{"images", out}});
    });
    svr_.Get(R"(/v1/images/(\d+))", [this](const httplib::Request& req, httplib::Response& res) {
      std::lock_guard<std::mutex> l(mu_);
      int id = std::stoi(req.matches[1]);
      if (!images_.count(id)) return error(res, 404, "not_found", "image " + std::to_string(id) + " not found");
      send(res, 200, images_[id]);
    });
    svr_.Get("/v1/captions", [this](const httplib::Request& req, httplib::Response& res) {
      std::lock_guard<std::mutex> l(mu_);
      json list = json::array();
      int cursor = req.has_param("cursor") ? std::stoi(req.get_param_value("cursor")) : 0;
      int limit = req.has_param("limit") ? std::stoi(req.get_param_value("limit")) : 100;
      json next = nullptr;
      for (auto& [id, c] : captions_) {
        if (id <= cursor) continue;
        if (req.has_param("status") && c["status"] != req.get_param_value("status")) continue;
        if (static_cast<int>(list.size()) == limit) {
          next = std::to_string(list.back()["id"].get<int>());
          break;
        }
        list.push_back(c);
      }
      send(res, 200, {{"captions", list}, {"next_cursor", next}});
    });
    svr_.Get(R"(/v1/captions/(\d+))", [this](const httplib::Request& req, httplib::Response& res) {
      std::lock_guard<std::mutex> l(mu_);
      int id = std::stoi(req.matches[1]);
      if (!captions_.count(id)) return error(res, 404, "not_found", "caption " + std::to_string(id) + " not found");
      json c = captions_[id];
      c["revisions"] = json::array({{{"revision", 1}, {"long", c["long"]}, {"short", c["short"]},
                                      {"status", "pending"}, {"editor", "teacher:gpt-4o"}, {"at", "t"}}});
      send(res, 200, c);
    });
    svr_.Patch(R"(/v1/captions/(\d+))", [this](const httplib::Request& req, httplib::Response& res) {
      std::lock_guard<std::mutex> l(mu_);
      int id = std::stoi(req.matches[1]);
      if (!seen_.empty()) seen_.back().body = req.body;  // mu_ is held
      if (!captions_.count(id)) return error(res, 404, "not_found", "caption " + std::to_string(id) + " not found");
      json b = json::parse(req.body);
      auto& c = captions_[id];
      for (const char* k : {"status", "long", "short"}) {
        if (b.contains(k)) c[k] = b[k];
      }
      c["revision"] = c["revision"].get<int>() + 1;
      send(res, 200, c);
    });
    svr_.Post("/v1/captions:import", [](const httplib::Request& req, httplib::Response& res) {
      json results = json::array();
      std::istringstream in(req.body);
      std::string line;
      int n = 0;
      while (std::getline(in, line)) {
        ++n;
        json j = json::parse(line, nullptr, false);
        if (j.is_discarded() || !j.contains("long")) {
          results.push_back({{"line", n}, {"status", "error"}, {"error", {{"message", "line " + std::to_string(n) + ": not a caption"}}}});
        } else {
          results.push_back({{"line", n}, {"status", "created"}, {"caption_id", 100 + n}});
        }
      }
      send(res, 200, {{"results", results}});
    });
    svr_.Get("/v1/captions:export", [this](const httplib::Request&, httplib::Response& res) {
      std::lock_guard<std::mutex> l(mu_);
      std::string out;
      for (auto& [id, c] : captions_) out += c.dump() + "\n";
      res.set_content(out, "application/x-ndjson");
    });
    svr_.Get("/v1/models", [this](const httplib::Request&, httplib::Response& res) {
      std::lock_guard<std::mutex> l(mu_);
      send(res, 200, {{"models", models_}});
    });
    svr_.Post(R"(/v1/models/([^/]+)/activate)", [this](const httplib::Request& req, httplib::Response& res) {
      std::lock_guard<std::mutex> l(mu_);
      json found;
      for (auto& m : models_) {
        m["active"] = m["version"] == req.matches[1].str();
        if (m["active"]) found = m;
      }
      if (found.is_null()) return error(res, 404, "not_found", "no model version " + req.matches[1].str());
      send(res, 200, found);
    });
    svr_.Post("/v1/jobs", [this](const httplib::Request& req, httplib::Response& res) {
      json b = json::parse(req.body);
      if (b.value("kind", "") != "llu_update") return error(res, 400, "invalid_request", "kind: unknown job kind");
      send(res, 201, job_json(7, 0.0, "queued"));
    });
    svr_.Get("/v1/jobs", [this](const httplib::Request&, httplib::Response& res) {
      send(res, 200, {{"jobs", json::array({job_json(7, 0.5, "running")})}, {"next_cursor", nullptr}});
    });
    svr_.Get(R"(/v1/jobs/(\d+))", [this](const httplib::Request& req, httplib::Response& res) {
      int id = std::stoi(req.matches[1]);
      if (id != 7) return error(res, 404, "not_found", "job " + std::to_string(id) + " not found");
      send(res, 200, job_json(7, 1.0, watched_ ? "succeeded" : "running"));
    });
    svr_.Get(R"(/v1/jobs/(\d+)/events)", [this](const httplib::Request&, httplib::Response& res) {
      res.set_chunked_content_provider("text/event-stream", [this](size_t, httplib::DataSink& sink) {
        std::string s = ": keep-alive\n\n";
        for (int i = 1; i <= 4; ++i) {
          s += "event: progress\ndata: " + job_json(7, 0.25 * i, i == 4 ? "succeeded" : "running").dump() + "\n\n";
        }
        watched_ = true;
        sink.write(s.data(), s.size());
        sink.done();
        return true;
      });
    });
  }

  httplib::Server svr_;
  std::thread thread_;
  int port_ = 0;
  std::mutex mu_;
  std::vector<Seen> seen_;
  std::map<int, json> images_, captions_;
  json models_;
  std::atomic<bool> watched_{false};
};

}  // namespace olivia::test
