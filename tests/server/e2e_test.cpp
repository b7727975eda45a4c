// End to end, on the real server: plans with frames fill the LLU buffer, 50
// captions are imported, the daemon queues and runs llu_update by itself, a new
// version becomes active with D_T rebuilt, while a second client keeps planning
// without one failed request; after a restart everything accepted is still there.
#include <gtest/gtest.h>

#include <atomic>
#include <set>

#include "daemon_helpers.hpp"
#include "server_fixture.hpp"

namespace olivia::server {
namespace {

using nlohmann::json;

// GET and parse, tolerating a slow answer on this loaded machine (retries, then fails the test).
json get_json(httplib::Client& c, const std::string& path) {
  for (int attempt = 0; attempt < 5; ++attempt) {
    auto r = c.Get(path.c_str());
    if (r) return json::parse(r->body, nullptr, false);
  }
  ADD_FAILURE() << "no answer to GET " << path;
  return json::object();
}

TEST(EndToEnd, LifelongLoopWithHotSwapAndRestart) {
  olivia::test::TempDir models, data;
  ServerConfig cfg;
  cfg.model_dir = olivia::test::write_lite_model(models / "v0001", 7,
                                                 {"an empty corridor, go straight", "two people approach, keep right",
                                                  "a group stands ahead, pass on the left", "a door opens, stop and wait"})
                      .string();
  cfg.data_dir = (data / "var").string();
  cfg.llu_batch = 50;
  cfg.llu_steps = 4;
  cfg.llu_lr = 3e-4;
  cfg.llu_dedup_cosine = 1.0;  // random weights map different frames close together
  std::set<std::string> shas;
  {
    olivia::test::ServerFixture f(cfg);
    auto c = f.client();
    // The second client plans all along.
    std::atomic<bool> stop{false};
    std::atomic<int> plans{0}, failures{0};
    std::set<std::string> versions_seen;
    std::mutex vmu;
    struct Join {
      std::atomic<bool>& stop;
      std::thread& t;
      ~Join() {
        stop = true;
        if (t.joinable()) t.join();
      }
    };
    std::thread robot;
    Join join_robot{stop, robot};
    robot = std::thread([&] {
      auto rc = f.client();
      rc.set_read_timeout(60, 0);
      std::uint64_t seed = 100000;
      while (!stop) {
        auto r = rc.Post("/v1/plan", olivia::test::plan_body(seed++, false).dump(), "application/json");
        if (!r || r->status != 200) {
          ++failures;
          continue;
        }
        ++plans;
        std::lock_guard lock(vmu);
        versions_seen.insert(json::parse(r->body)["model_version"].get<std::string>());
      }
    });

    // 1. Frames arrive with plans (store: true) and enter the buffer.
    for (int i = 0; i < 55; ++i) {
      auto r = c.Post("/v1/plan", olivia::test::plan_body(static_cast<std::uint64_t>(i)).dump(), "application/json");
      ASSERT_TRUE(r);
      ASSERT_EQ(r->status, 200) << r->body;
      shas.insert(json::parse(r->body)["image_sha256"].get<std::string>());
    }
    f.app().plans().buffer().flush();
    auto listed = get_json(c, "/v1/images?status=buffered&limit=500")["images"];
    ASSERT_EQ(listed.size(), 55u);

    // 2. An operator imports 50 captions (JSONL, by sha256).
    std::string jsonl;
    int n = 0;
    for (const auto& sha : shas) {
      if (n == 50) break;
      jsonl += json{{"image_sha256", sha},
                    {"long", "frame " + std::to_string(n) + ": people ahead on the " + (n % 2 ? "left" : "right") +
                                 ", the robot should " + (n % 3 ? "keep right" : "slow down")},
                    {"short", n % 3 ? "keep right" : "slow down"},
                    {"source", "operator:alice"}}
                   .dump() +
               "\n";
      ++n;
    }
    c.set_read_timeout(120, 0);
    auto imp = c.Post("/v1/captions:import", jsonl, "application/x-ndjson");
    ASSERT_TRUE(imp);
    ASSERT_EQ(imp->status, 201) << imp->body;
    EXPECT_EQ(json::parse(imp->body)["created"], 50);

    // 3. The daemon queued llu_update by itself; it runs, passes the gate, activates v0002.
    json job;
    for (int i = 0; i < 5400; ++i) {
      auto jobs = get_json(c, "/v1/jobs?kind=llu_update")["jobs"];
      if (jobs.is_array() && !jobs.empty()) {
        job = jobs[0];
        if (job["state"] != "queued" && job["state"] != "running") break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    ASSERT_EQ(job["state"], "succeeded") << job.dump();
    EXPECT_EQ(job["params"]["trigger"], "buffer");
    EXPECT_EQ(job["metrics"]["gate_passed"], true);
    EXPECT_EQ(job["metrics"]["batch"]["images"], 50);
    EXPECT_LT(job["metrics"]["batch"]["loss_after"].get<double>(), job["metrics"]["batch"]["loss_before"].get<double>());
    EXPECT_EQ(job["metrics"]["model_version"], "v0002");
    // Every step's loss, however fast the job ran (the console draws the curve from it).
    const json& curve = job["metrics"]["loss_curve"];
    ASSERT_TRUE(curve.is_array()) << job["metrics"].dump();
    ASSERT_EQ(curve.size(), job["metrics"]["steps"].get<std::size_t>());
    for (std::size_t i = 0; i < curve.size(); ++i) EXPECT_EQ(curve[i][0], static_cast<int>(i) + 1);

    auto m = get_json(c, "/v1/models");
    ASSERT_EQ(m["models"].size(), 2u);
    EXPECT_EQ(m["serving"], "v0002");
    EXPECT_EQ(m["models"][1]["version"], "v0002");
    EXPECT_EQ(m["models"][1]["active"], true);
    EXPECT_EQ(m["models"][1]["parent"], "v0001");
    EXPECT_TRUE(std::filesystem::is_regular_file(data / "var" / "models" / "v0002" / "model.safetensors"));
    auto bank = get_json(c, "/v1/bank");
    EXPECT_EQ(bank["model_version"], "v0002");
    EXPECT_EQ(bank["bank_version"], "v0002");
    EXPECT_EQ(bank["size"], 4 + 50);
    EXPECT_EQ(get_json(c, "/v1/images?status=trained&limit=500")["images"].size(), 50u);

    // Plans now run on v0002, and the other client never saw a failure.
    auto after = c.Post("/v1/plan", olivia::test::plan_body(999, false).dump(), "application/json");
    ASSERT_TRUE(after);
    EXPECT_EQ(json::parse(after->body)["model_version"], "v0002");
    const int before_stop = plans.load();
    while (plans.load() < before_stop + 3) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    stop = true;
    robot.join();
    EXPECT_EQ(failures.load(), 0);
    EXPECT_GT(plans.load(), 0);
    EXPECT_TRUE(versions_seen.count("v0002"));
  }

  // 4. Restart on the same data directory, without --model: the store's active version.
  ServerConfig again = cfg;
  again.model_dir.clear();
  olivia::test::ServerFixture f2(again);
  auto c2 = f2.client();
  auto ready = get_json(c2, "/readyz");
  EXPECT_EQ(ready["model_version"], "v0002");
  EXPECT_EQ(get_json(c2, "/v1/captions?status=accepted&limit=500")["captions"].size(), 50u);
  auto imgs = get_json(c2, "/v1/images?limit=500")["images"];
  EXPECT_EQ(imgs.size(), 55u);
  for (const auto& img : imgs) {
    auto content = c2.Get(("/v1/images/" + std::to_string(img["id"].get<int>()) + "/content").c_str());
    ASSERT_TRUE(content);
    ASSERT_EQ(content->status, 200);
    EXPECT_TRUE(shas.count(img["sha256"].get<std::string>()));
  }
  auto m2 = get_json(c2, "/v1/models")["models"];
  ASSERT_EQ(m2.size(), 2u);
  EXPECT_EQ(m2[1]["active"], true);
  EXPECT_EQ(get_json(c2, "/v1/bank")["size"], 54);
  auto p = c2.Post("/v1/plan", olivia::test::plan_body(5, false).dump(), "application/json");
  ASSERT_TRUE(p);
  EXPECT_EQ(json::parse(p->body)["model_version"], "v0002");
  // Rollback to the original version still works after the restart.
  c2.set_read_timeout(60, 0);
  auto rb = c2.Post("/v1/models/v0001/activate", "", "application/json");
  ASSERT_TRUE(rb);
  EXPECT_EQ(rb->status, 200);
  EXPECT_EQ(get_json(c2, "/readyz")["model_version"], "v0001");
}

}  // namespace
}  // namespace olivia::server
