// The fine-tuning jobs (server/src/job_llu_update.cpp, job_train.cpp) over the real server: an activation made
// while an llu_update runs (an operator's rollback) wins over the update's result, which
// is registered but not activated and says so; the daemon's fine-tuning settings are
// the shared ones that `olivia eval --table2` measures.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>

#include "daemon_helpers.hpp"
#include "olivia/model/finetune.hpp"
#include "server_fixture.hpp"

namespace olivia::server {
namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

json wait_job(httplib::Client& c, std::int64_t id, const std::function<bool(const json&)>& done, int seconds = 300) {
  json j;
  for (int i = 0; i < seconds * 50; ++i) {
    auto r = c.Get(("/v1/jobs/" + std::to_string(id)).c_str());
    if (r && r->status == 200) {
      j = json::parse(r->body);
      if (done(j)) return j;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ADD_FAILURE() << "job " << id << " did not reach the expected state: " << j.dump();
  return j;
}

bool finished(const json& j) { return j["state"] != "running" && j["state"] != "queued"; }
bool stepping(const json& j) { return finished(j) || j["progress"]["step"].get<int>() >= 1; }

// Four uploaded frames, each with its own accepted caption; their ids.
json captioned_images(httplib::Client& c) {
  const char* what[] = {"a man walks toward the robot on the left", "two nurses talk in the middle of the hall",
                        "a wet floor sign stands on the right", "a child runs across the corridor"};
  json up = {{"images", json::array()}};
  for (int i = 0; i < 4; ++i) up["images"].push_back(olivia::test::b64(olivia::test::synthetic_frame(300 + i)));
  const json uploaded = json::parse(c.Post("/v1/images", up.dump(), "application/json")->body);
  json ids = json::array();
  for (const auto& img : uploaded["images"]) {
    ids.push_back(img["id"]);
    const json cap = {{"long", what[ids.size() - 1]}, {"short", what[ids.size() - 1]}};
    auto r = c.Post(("/v1/images/" + std::to_string(img["id"].get<int>()) + "/captions").c_str(), cap.dump(),
                    "application/json");
    EXPECT_EQ(r->status, 201) << r->body;
  }
  return ids;
}

std::int64_t post_llu(httplib::Client& c, const json& ids, int steps) {
  const json body = {{"kind", "llu_update"}, {"params", {{"image_ids", ids}, {"steps", steps}, {"lr", 1e-3}}}};
  auto r = c.Post("/v1/jobs", body.dump(), "application/json");
  EXPECT_EQ(r->status, 201) << r->body;
  return json::parse(r->body)["id"].get<std::int64_t>();
}

json models_by_version(httplib::Client& c) {
  const json listed = json::parse(c.Get("/v1/models")->body);
  json out = json::object();
  for (const auto& m : listed["models"]) out[m["version"].get<std::string>()] = m;
  return out;
}

ServerConfig lite_config(const olivia::test::TempDir& models) {
  ServerConfig cfg;
  cfg.model_dir = olivia::test::write_lite_model(models / "v0001", 7, {"keep right", "stop and wait"}).string();
  cfg.llu_batch = 1000;  // no automatic update
  return cfg;
}

// Steps that keep an llu_update running for about `seconds`, from a 20-step one that
// took `took` (at least 60, so the activation lands mid-run on any machine).
int steps_for(double seconds, Clock::duration took) {
  const double per_step = std::chrono::duration<double>(took).count() / 20.0;
  return std::clamp(static_cast<int>(seconds / std::max(per_step, 1e-4)), 60, 4000);
}

// Issue 16, item 7: v0001 -> llu_update -> v0002 active; a second llu_update starts from
// v0002; while it runs the operator rolls back to v0001. The rollback stays: the job's
// v0003 is registered (parent v0002) but not activated, and its result says why.
TEST(Llu, ARollbackDuringAnUpdateWinsOverTheUpdatesResult) {
  olivia::test::TempDir models;
  olivia::test::ServerFixture f(lite_config(models));
  auto c = f.client();
  const json ids = captioned_images(c);
  ASSERT_EQ(ids.size(), 4u);

  const auto t0 = Clock::now();
  const json first = wait_job(c, post_llu(c, ids, 20), finished);
  const auto took = Clock::now() - t0;
  ASSERT_EQ(first["state"], "succeeded") << first.dump();
  EXPECT_EQ(first["metrics"]["activated"], true);
  EXPECT_EQ(first["metrics"]["model_version"], "v0002");
  ASSERT_EQ(f.app().models().current()->version, "v0002");

  const auto id = post_llu(c, ids, steps_for(6.0, took));
  wait_job(c, id, stepping);
  auto rollback = c.Post("/v1/models/v0001/activate", "", "application/json");
  ASSERT_EQ(rollback->status, 200) << rollback->body;
  const json during = json::parse(c.Get(("/v1/jobs/" + std::to_string(id)).c_str())->body);
  ASSERT_EQ(during["state"], "running") << "the update ended before the rollback; " << during.dump();

  const json done = wait_job(c, id, finished);
  ASSERT_EQ(done["state"], "succeeded") << done.dump();
  EXPECT_EQ(done["metrics"]["activated"], false) << done.dump();
  EXPECT_EQ(done["metrics"]["model_version"], "v0003");
  EXPECT_EQ(done["metrics"]["active_version"], "v0001");
  const std::string reason = done["metrics"].value("reason", "");
  EXPECT_NE(reason.find("the active version changed from v0002 to v0001 while the job ran"), std::string::npos)
      << reason;
  EXPECT_NE(reason.find("v0003 is registered, not activated"), std::string::npos) << reason;

  // The operator's choice is what serves and what the store says is active.
  EXPECT_EQ(f.app().models().current()->version, "v0001");
  const json ms = models_by_version(c);
  ASSERT_TRUE(ms.contains("v0003")) << ms.dump();
  EXPECT_EQ(ms["v0001"]["active"], true);
  EXPECT_EQ(ms["v0003"]["active"], false);
  EXPECT_EQ(ms["v0003"]["parent"], "v0002");
  // v0003 is a complete version: the operator can still activate it by hand.
  auto later = c.Post("/v1/models/v0003/activate", "", "application/json");
  EXPECT_EQ(later->status, 200) << later->body;
  EXPECT_EQ(f.app().models().current()->version, "v0003");
}

// The same when the activation names the job's own parent: the operator said "v0001",
// after the job began, and that stands.
TEST(Llu, ReactivatingTheParentDuringAnUpdateAlsoWins) {
  olivia::test::TempDir models;
  olivia::test::ServerFixture f(lite_config(models));
  auto c = f.client();
  const json ids = captioned_images(c);
  const auto t0 = Clock::now();
  const json probe = wait_job(c, post_llu(c, ids, 20), finished);  // v0002, then back to v0001
  const auto took = Clock::now() - t0;
  ASSERT_EQ(probe["state"], "succeeded") << probe.dump();
  ASSERT_EQ(c.Post("/v1/models/v0001/activate", "", "application/json")->status, 200);

  const auto id = post_llu(c, ids, steps_for(6.0, took));
  wait_job(c, id, stepping);
  ASSERT_EQ(c.Post("/v1/models/v0001/activate", "", "application/json")->status, 200);
  ASSERT_EQ(json::parse(c.Get(("/v1/jobs/" + std::to_string(id)).c_str())->body)["state"], "running");
  const json done = wait_job(c, id, finished);
  ASSERT_EQ(done["state"], "succeeded") << done.dump();
  EXPECT_EQ(done["metrics"]["activated"], false);
  EXPECT_NE(done["metrics"].value("reason", "").find("v0001 was activated again while the job ran"),
            std::string::npos)
      << done.dump();
  EXPECT_EQ(f.app().models().current()->version, "v0001");
  EXPECT_EQ(models_by_version(c)["v0003"]["active"], false);
}

// The daemon's defaults are the shared fine-tuning settings, the ones `olivia eval
// --table2` uses when no flag overrides them: one update, measured and shipped.
TEST(Llu, TheDaemonsDefaultsAreTheSharedFineTuningSettings) {
  const ServerConfig cfg;
  const model::FineTuneSettings s;
  EXPECT_EQ(static_cast<float>(cfg.llu_lr), s.lr);
  EXPECT_EQ(cfg.llu_steps, s.llu_steps);
  EXPECT_EQ(cfg.llu_probe_drop, s.max_probe_drop);
  EXPECT_EQ(static_cast<float>(cfg.llu_anchor), s.anchor_weight);
}

}  // namespace
}  // namespace olivia::server
