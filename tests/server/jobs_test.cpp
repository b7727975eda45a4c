// Jobs over the real server: server-sent progress events, cancel at the next step,
// and no job left running after a restart.
#include <gtest/gtest.h>

#include "daemon_helpers.hpp"
#include "server_fixture.hpp"

namespace olivia::server {
namespace {

using nlohmann::json;

json wait_job(httplib::Client& c, std::int64_t id, const std::function<bool(const json&)>& done, int seconds = 120) {
  json j;
  for (int i = 0; i < seconds * 20; ++i) {
    auto r = c.Get(("/v1/jobs/" + std::to_string(id)).c_str());
    if (r && r->status == 200) {
      j = json::parse(r->body);
      if (done(j)) return j;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ADD_FAILURE() << "job " << id << " did not reach the expected state: " << j.dump();
  return j;
}

ServerConfig lite_config(const olivia::test::TempDir& models) {
  ServerConfig cfg;
  cfg.model_dir = olivia::test::write_lite_model(models / "v0001", 7, {"keep right", "stop and wait"}).string();
  return cfg;
}

TEST(Jobs, EventsStreamProgressUntilTheJobEnds) {
  olivia::test::TempDir models;
  olivia::test::ServerFixture f(lite_config(models));
  auto c = f.client();
  auto r = c.Post("/v1/bank:rebuild", "", "application/json");
  ASSERT_EQ(r->status, 202) << r->body;
  const auto id = json::parse(r->body)["job"]["id"].get<std::int64_t>();
  std::string events;
  auto res = c.Get(("/v1/jobs/" + std::to_string(id) + "/events").c_str(), [&](const char* data, size_t n) {
    events.append(data, n);
    return true;
  });
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(res->get_header_value("Content-Type"), "text/event-stream");
  EXPECT_NE(events.find("event: progress"), std::string::npos) << events;
  EXPECT_NE(events.find("event: end"), std::string::npos) << events;
  EXPECT_NE(events.find("\"succeeded\""), std::string::npos) << events;
  auto job = json::parse(c.Get(("/v1/jobs/" + std::to_string(id)).c_str())->body);
  EXPECT_EQ(job["state"], "succeeded");
  EXPECT_EQ(job["metrics"]["bank_size"], 2);
}

TEST(Jobs, CancelStopsARunningJobAtItsNextStep) {
  olivia::test::TempDir models;
  auto cfg = lite_config(models);
  cfg.llu_batch = 1000;  // no automatic update
  olivia::test::ServerFixture f(cfg);
  auto c = f.client();
  json up = {{"images", {olivia::test::b64(olivia::test::synthetic_frame(1)), olivia::test::b64(olivia::test::synthetic_frame(2))}}};
  auto imgs = json::parse(c.Post("/v1/images", up.dump(), "application/json")->body)["images"];
  for (auto& img : imgs) {
    c.Post(("/v1/images/" + std::to_string(img["id"].get<int>()) + "/captions").c_str(),
           R"({"long": "people ahead, keep right", "short": "keep right"})", "application/json");
  }
  auto r = c.Post("/v1/jobs", R"({"kind": "llu_update", "params": {"steps": 100000}})", "application/json");
  ASSERT_EQ(r->status, 201) << r->body;
  const auto id = json::parse(r->body)["id"].get<std::int64_t>();
  EXPECT_EQ(c.Post("/v1/jobs", R"({"kind": "llu_update"})", "application/json")->status, 409);  // one at a time
  wait_job(c, id, [](const json& j) { return j["state"] == "running" && j["progress"]["step"].get<int>() >= 1; });
  auto cancel = c.Post(("/v1/jobs/" + std::to_string(id) + "/cancel").c_str(), "", "application/json");
  EXPECT_EQ(cancel->status, 202) << cancel->body;
  auto done = wait_job(c, id, [](const json& j) { return j["state"] != "running"; });
  EXPECT_EQ(done["state"], "cancelled");
  EXPECT_EQ(c.Post(("/v1/jobs/" + std::to_string(id) + "/cancel").c_str(), "", "application/json")->status, 409);
  // Nothing new was activated.
  EXPECT_EQ(json::parse(c.Get("/v1/models")->body)["models"].size(), 1u);
}

TEST(Jobs, NoJobIsLeftRunningAfterARestart) {
  olivia::test::TempDir models, data;
  auto cfg = lite_config(models);
  cfg.data_dir = (data / "var").string();
  std::int64_t requeued = 0, failed = 0;
  {
    std::filesystem::create_directories(cfg.data_dir);
    store::Database db(std::filesystem::path(cfg.data_dir) / "olivia.db");
    db.write([&](store::Connection& c) {
      // Left running by a process that died: one already on its last attempt (failed) ...
      failed = store::enqueue_job(c, "llu_update", json::object());
      store::claim_next_job(c, "oliviad:dead", 0.0, 30.0);
      store::recover_jobs(c, "x", 1e12, 5, true);
      store::claim_next_job(c, "oliviad:dead", 0.0, 30.0);
      // ... and one on its first (requeued, then run).
      requeued = store::enqueue_job(c, "rebuild_bank", json::object());
      store::claim_next_job(c, "oliviad:dead", 0.0, 30.0);
    });
  }
  olivia::test::ServerFixture f(cfg);
  auto c = f.client();
  auto a = wait_job(c, requeued, [](const json& j) { return j["state"] == "succeeded"; });
  EXPECT_EQ(a["attempts"], 2);
  auto b = wait_job(c, failed, [](const json& j) { return j["state"] != "running" && j["state"] != "queued"; });
  EXPECT_EQ(b["state"], "failed");
  EXPECT_NE(b["error"].get<std::string>().find("lease"), std::string::npos) << b.dump();
  auto running = json::parse(c.Get("/v1/jobs?state=running")->body)["jobs"];
  EXPECT_TRUE(running.empty()) << running.dump();
}

}  // namespace
}  // namespace olivia::server
