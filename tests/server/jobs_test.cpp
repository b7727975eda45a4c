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

TEST(Jobs, TrainJobRedistilsOnEveryCuratedImage) {
  olivia::test::TempDir models;
  auto cfg = lite_config(models);
  cfg.llu_batch = 1000;  // no automatic update
  olivia::test::ServerFixture f(cfg);
  auto c = f.client();
  const char* what[] = {"a man walks toward the robot on the left", "two nurses talk in the middle of the hall",
                        "a wet floor sign stands on the right", "a child runs across the corridor",
                        "an empty hallway with a door at the end", "a queue of people waits by the desk"};
  json up = {{"images", json::array()}};
  for (int i = 0; i < 12; ++i) up["images"].push_back(olivia::test::b64(olivia::test::synthetic_frame(40 + i)));
  auto imgs = json::parse(c.Post("/v1/images", up.dump(), "application/json")->body)["images"];
  ASSERT_EQ(imgs.size(), 12u);
  for (std::size_t i = 0; i < imgs.size(); ++i) {
    json cap = {{"long", std::string(what[i % 6]) + ", frame " + std::to_string(i)}, {"short", what[i % 6]}};
    auto r = c.Post(("/v1/images/" + std::to_string(imgs[i]["id"].get<int>()) + "/captions").c_str(), cap.dump(),
                    "application/json");
    ASSERT_EQ(r->status, 201) << r->body;
  }
  auto r = c.Post("/v1/jobs", R"({"kind": "train", "params": {"epochs": 3, "batch": 5, "lr": 0.0005, "seed": 3}})",
                  "application/json");
  ASSERT_EQ(r->status, 201) << r->body;
  const auto id = json::parse(r->body)["id"].get<std::int64_t>();
  const json done = wait_job(c, id, [](const json& j) { return j["state"] != "running" && j["state"] != "queued"; });
  // 12 images: 2 held out, 10 trained on in batches of 5 for 3 epochs.
  EXPECT_EQ(done["progress"]["step"], 6) << done.dump();
  const json active = json::parse(c.Get("/v1/models")->body);
  std::string active_version;
  for (const auto& m : active["models"])
    if (m["active"] == true) active_version = m["version"];
  if (done["state"] == "succeeded") {
    EXPECT_EQ(done["metrics"]["train"]["images"], 10);
    EXPECT_EQ(done["metrics"]["held_out"]["images"], 2);
    EXPECT_EQ(done["metrics"]["loss_curve"].size(), 6u);  // one [step, loss] per minibatch step
    EXPECT_LT(done["metrics"]["held_out"]["loss_after"].get<double>(), done["metrics"]["held_out"]["loss_before"].get<double>());
    EXPECT_EQ(active_version, "v0002");
    const json trained = json::parse(c.Get("/v1/images?status=trained")->body);
    EXPECT_EQ(trained["images"].size(), 10u);
  } else {
    // The gate said no: nothing changed, and the error says why.
    EXPECT_EQ(done["state"], "failed");
    EXPECT_NE(done["error"].get<std::string>().find("quality gate"), std::string::npos) << done.dump();
    EXPECT_EQ(active_version, "v0001");
  }
}

TEST(Jobs, AFailedBatchIsLeftOutOfTheNextAutomaticUpdate) {
  olivia::test::TempDir models;
  auto cfg = lite_config(models);
  cfg.llu_batch = 3;
  cfg.llu_steps = 2;
  cfg.llu_lr = 0.0;  // the weights cannot move, so the gate (batch loss must fall) says no
  olivia::test::ServerFixture f(cfg);
  auto c = f.client();
  auto caption = [&](int first) {
    json up = {{"images", json::array()}};
    for (int i = 0; i < 3; ++i) up["images"].push_back(olivia::test::b64(olivia::test::synthetic_frame(first + i)));
    std::vector<std::int64_t> ids;
    const json uploaded = json::parse(c.Post("/v1/images", up.dump(), "application/json")->body);
    for (const auto& img : uploaded["images"]) {
      ids.push_back(img["id"].get<std::int64_t>());
      auto r = c.Post(("/v1/images/" + std::to_string(ids.back()) + "/captions").c_str(),
                      R"({"long": "a man walks toward the robot, keep right", "short": "keep right"})", "application/json");
      EXPECT_EQ(r->status, 201) << r->body;
    }
    return ids;
  };
  auto llu_jobs = [&] { return json::parse(c.Get("/v1/jobs?kind=llu_update")->body)["jobs"]; };
  auto wait_jobs = [&](std::size_t n) {
    for (int i = 0; i < 200 && llu_jobs().size() < n; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    return llu_jobs();
  };
  const auto first = caption(70);
  ASSERT_EQ(wait_jobs(1).size(), 1u);  // |B| captioned images queue one by themselves
  const auto id1 = llu_jobs()[0]["id"].get<std::int64_t>();
  const json failed = wait_job(c, id1, [](const json& j) { return j["state"] == "failed"; });
  EXPECT_NE(failed["error"].get<std::string>().find("quality gate"), std::string::npos) << failed.dump();
  // Another caption change does not retry the same batch.
  c.Post(("/v1/images/" + std::to_string(first[0]) + "/captions").c_str(),
         R"({"long": "a man walks toward the robot, keep to the right", "short": "keep right"})", "application/json");
  EXPECT_EQ(llu_jobs().size(), 1u);
  // |B| other captioned images do queue the next one, on those images.
  const auto second = caption(80);
  const auto jobs = wait_jobs(2);
  ASSERT_EQ(jobs.size(), 2u) << jobs.dump();
  const json next = jobs[0]["id"] == id1 ? jobs[1] : jobs[0];
  std::vector<std::int64_t> got;
  for (const auto& v : next["params"]["image_ids"]) got.push_back(v.get<std::int64_t>());
  EXPECT_EQ(got, second);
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
    db.write([&](store::Writer& c) {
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
