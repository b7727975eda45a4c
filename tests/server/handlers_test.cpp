// The feature routes through App::handle, without sockets: plan, embed, retrieve,
// curation, bank growth, activation (hot swap and rollback).
#include <gtest/gtest.h>
#include <pthread.h>
#include <sched.h>

#include <array>

#include "daemon_helpers.hpp"

namespace olivia::server {
namespace {

using olivia::test::body_json;
using olivia::test::call;

struct LocalApp {
  olivia::test::TempDir dir{"olivia-handlers"};
  std::unique_ptr<App> app;
  explicit LocalApp(ServerConfig c = {}) {
    olivia::test::write_lite_model(dir / "v0001", 7, {"a person walks on the left, keep right",
                                                       "a group blocks the corridor, stop and wait",
                                                       "an empty hallway, go straight"});
    c.data_dir = (dir / "data").string();
    c.model_dir = (dir / "v0001").string();
    c.llu_dedup_cosine = 1.0;
    app = std::make_unique<App>(c);
    app->start_model_load();
    app->wait_model_load();
  }
};

TEST(Handlers, PlanAnswersTrajectoriesControlAndContext) {
  LocalApp l;
  auto r = call(*l.app, "POST", "/v1/plan", olivia::test::plan_body(1).dump());
  ASSERT_EQ(r.status, 200) << r.body;
  auto j = body_json(r);
  EXPECT_EQ(j["model_version"], "v0001");
  ASSERT_EQ(j["trajectories"].size(), 5u);
  EXPECT_EQ(j["trajectories"][0]["poses"].size(), 11u);
  EXPECT_EQ(j["trajectories"][0]["poses"][0], nlohmann::json::array({0.0, 0.0, 0.0, 0.0}));  // x, y, phi, t
  EXPECT_GE(j["selected"].get<int>(), 0);
  EXPECT_LT(j["selected"].get<int>(), 5);
  EXPECT_TRUE(j["control"]["v"].is_number());
  EXPECT_TRUE(j["context"]["caption"].is_string());
  EXPECT_EQ(j["lidar_points"], 64);
  EXPECT_EQ(j["buffer"], "queued");
  for (const char* k : {"decode", "image_encoder", "retrieve", "tpn", "tsm", "total"}) {
    EXPECT_TRUE(j["timing_ms"][k].is_number()) << k;
  }
  l.app->plans().buffer().flush();
  auto imgs = body_json(call(*l.app, "GET", "/v1/images?status=buffered"));
  ASSERT_EQ(imgs["images"].size(), 1u);
  EXPECT_EQ(imgs["images"][0]["sha256"], j["image_sha256"]);
  EXPECT_EQ(imgs["images"][0]["origin"], "plan");
  EXPECT_EQ(imgs["images"][0]["robot_id"], "jackal-3");
}

// The robot's side: odometry in, timed poses, the goal's state and the shield out.
TEST(Handlers, PlanTakesOdometryAndAnswersTimedPosesTheGoalAndTheShield) {
  LocalApp l;
  auto body = olivia::test::plan_body(2, false);
  body["velocity"] = {{"v", 0.8}, {"omega", 0.0}};
  body["shield"] = false;
  auto j = body_json(call(*l.app, "POST", "/v1/plan", body.dump()));
  ASSERT_TRUE(j["control"]["v"].is_number()) << j.dump();
  // From 0.8 m/s the command is within a_max * control_dt (0.1 m/s) of it; from rest
  // it could never exceed 0.1.
  EXPECT_GE(j["control"]["v"].get<double>(), 0.7 - 1e-6);
  EXPECT_LE(j["control"]["v"].get<double>(), 0.9 + 1e-6);
  for (const auto& t : j["trajectories"]) {
    for (std::size_t p = 0; p < t["poses"].size(); ++p) EXPECT_NEAR(t["poses"][p][3].get<double>(), 0.4 * p, 1e-9);
  }
  EXPECT_EQ(j["goal"]["mode"], "track");
  EXPECT_EQ(j["goal"]["reached"], false);
  EXPECT_NEAR(j["goal"]["distance"].get<double>(), std::hypot(4.0, 0.5), 1e-6);
  EXPECT_EQ(j["shield"]["enabled"], false);

  // A robot boxed in by LiDAR points closer than its radius: the shield (on by default)
  // finds no safe trajectory and brakes within the limits.
  auto boxed = olivia::test::plan_body(2, false);
  boxed["lidar"] = {{"format", "xyz_f32"},
                    {"data", olivia::test::b64(olivia::test::xyz_bytes(olivia::test::ring_points(64, 0.2f)))}};
  boxed["velocity"] = {{"v", 0.5}, {"omega", 0.0}};
  auto s = body_json(call(*l.app, "POST", "/v1/plan", boxed.dump()));
  EXPECT_EQ(s["shield"]["enabled"], true);
  EXPECT_EQ(s["shield"]["action"], "stop");
  EXPECT_EQ(s["shield"]["unsafe"].size(), 5u);
  EXPECT_NEAR(s["control"]["v"].get<double>(), 0.4, 1e-6);

  // At the goal: reached, and the command comes to rest.
  auto at = olivia::test::plan_body(2, false);
  at["goal"] = {{"x", 0.05}, {"y", 0.0}};
  at["velocity"] = {{"v", 0.05}, {"omega", 0.0}};
  auto g = body_json(call(*l.app, "POST", "/v1/plan", at.dump()));
  EXPECT_EQ(g["goal"]["reached"], true);
  EXPECT_NEAR(g["control"]["v"].get<double>(), 0.0, 1e-9);
  for (const auto& t : g["trajectories"]) {  // nothing past a goal 5 cm ahead
    for (const auto& p : t["poses"]) EXPECT_LE(std::hypot(p[0].get<double>(), p[1].get<double>()), 0.05 + 0.15 + 1e-6);
  }
  // Behind: a turn in place.
  auto behind = olivia::test::plan_body(2, false);
  behind["goal"] = {{"x", -3.0}, {"y", 0.0}};
  auto b = body_json(call(*l.app, "POST", "/v1/plan", behind.dump()));
  EXPECT_EQ(b["goal"]["mode"], "turn_to_goal");
  EXPECT_NEAR(b["control"]["v"].get<double>(), 0.0, 1e-9);
  EXPECT_GT(std::abs(b["control"]["omega"].get<double>()), 0.0);
  // Odometry out of any robot's reach is a 400.
  auto bad = olivia::test::plan_body(2, false);
  bad["velocity"] = {{"v", 1e6}};
  EXPECT_EQ(call(*l.app, "POST", "/v1/plan", bad.dump()).status, 400);
}

TEST(Handlers, PlanWithStoreFalseOrSampledOutLeavesTheBufferAlone) {
  ServerConfig c;
  c.llu_sample = 0.0;
  LocalApp l(c);
  auto r1 = call(*l.app, "POST", "/v1/plan", olivia::test::plan_body(2, false).dump());
  EXPECT_EQ(body_json(r1)["buffer"], "off");
  auto r2 = call(*l.app, "POST", "/v1/plan", olivia::test::plan_body(3, true).dump());
  EXPECT_EQ(body_json(r2)["buffer"], "sampled_out");
  l.app->plans().buffer().flush();
  EXPECT_EQ(body_json(call(*l.app, "GET", "/v1/images"))["images"].size(), 0u);
}

TEST(Handlers, NearDuplicateFramesAreDroppedByEmbeddingCosine) {
  ServerConfig c;
  LocalApp l(c);
  // Same model, dedup at 0.5: the second, different frame is "near" the first for a
  // random encoder only if cosine > 0.5; identical bytes always are.
  auto body = olivia::test::plan_body(4).dump();
  call(*l.app, "POST", "/v1/plan", body);
  l.app->plans().buffer().flush();
  call(*l.app, "POST", "/v1/plan", body);
  l.app->plans().buffer().flush();
  EXPECT_EQ(body_json(call(*l.app, "GET", "/v1/images"))["images"].size(), 1u);
  EXPECT_GE(l.app->plans().buffer().counts().duplicate, 1u);
}

TEST(Handlers, EmbeddingsAreNormalisedAndRetrieveRanksTheBank) {
  LocalApp l;
  auto r = call(*l.app, "POST", "/v1/embed/text", R"({"texts": ["keep right", "stop"]})");
  ASSERT_EQ(r.status, 200) << r.body;
  auto j = body_json(r);
  ASSERT_EQ(j["embeddings"].size(), 2u);
  double n = 0;
  for (auto& v : j["embeddings"][0]) n += v.get<double>() * v.get<double>();
  EXPECT_NEAR(n, 1.0, 1e-4);
  EXPECT_EQ(j["dim"], 128);
  auto ids = call(*l.app, "POST", "/v1/embed/text", R"({"token_ids": [[49406, 320, 49407]]})");
  EXPECT_EQ(ids.status, 400) << ids.body;  // outside the lite vocabulary (4096)
  EXPECT_NE(body_json(ids)["error"]["message"].get<std::string>().find("token_ids[0][0]"), std::string::npos);
  auto ok_ids = call(*l.app, "POST", "/v1/embed/text", R"({"token_ids": [[512, 100, 513]]})");
  EXPECT_EQ(ok_ids.status, 200) << ok_ids.body;

  nlohmann::json img = {{"images", {olivia::test::b64(olivia::test::synthetic_frame(9))}}};
  auto e = call(*l.app, "POST", "/v1/embed/image", img.dump());
  ASSERT_EQ(e.status, 200) << e.body;
  EXPECT_EQ(body_json(e)["embeddings"][0].size(), 128u);

  nlohmann::json q = {{"image", olivia::test::b64(olivia::test::synthetic_frame(9))}, {"k", 2}};
  auto rr = call(*l.app, "POST", "/v1/retrieve", q.dump());
  ASSERT_EQ(rr.status, 200) << rr.body;
  auto res = body_json(rr)["results"];
  ASSERT_EQ(res.size(), 2u);
  EXPECT_GE(res[0]["similarity"].get<double>(), res[1]["similarity"].get<double>());
  EXPECT_EQ(body_json(rr)["bank_size"], 3);
}

TEST(Handlers, AcceptedCaptionsGrowTheBankAndRejectedOnesLeaveIt) {
  LocalApp l;
  nlohmann::json up = {{"image", olivia::test::b64(olivia::test::synthetic_frame(11))}};
  auto u = call(*l.app, "POST", "/v1/images", up.dump());
  ASSERT_EQ(u.status, 201) << u.body;
  const auto id = body_json(u)["images"][0]["id"].get<int>();
  // The same bytes again: deduplicated.
  auto again = call(*l.app, "POST", "/v1/images", up.dump());
  EXPECT_EQ(again.status, 200);
  EXPECT_EQ(body_json(again)["images"][0]["created"], false);

  auto c = call(*l.app, "POST", "/v1/images/" + std::to_string(id) + "/captions",
                R"({"long": "a child runs across, slow down", "short": "slow down", "source": "teacher:gpt-4o"})");
  ASSERT_EQ(c.status, 201) << c.body;
  auto cap = body_json(c);
  EXPECT_EQ(cap["status"], "pending");
  EXPECT_EQ(body_json(call(*l.app, "GET", "/v1/bank"))["size"], 3);
  const auto cid = std::to_string(cap["id"].get<int>());
  auto p = call(*l.app, "PATCH", "/v1/captions/" + cid, R"({"action": "accept"})");
  ASSERT_EQ(p.status, 200) << p.body;
  EXPECT_EQ(body_json(p)["revisions"].size(), 2u);
  EXPECT_EQ(body_json(call(*l.app, "GET", "/v1/bank"))["size"], 4);
  EXPECT_EQ(body_json(call(*l.app, "GET", "/v1/images/" + std::to_string(id)))["status"], "captioned");
  call(*l.app, "PATCH", "/v1/captions/" + cid, R"({"status": "rejected"})");
  EXPECT_EQ(body_json(call(*l.app, "GET", "/v1/bank"))["size"], 3);
  auto audit = body_json(call(*l.app, "GET", "/v1/audit"));
  std::set<std::string> actions;
  for (auto& e : audit["entries"]) actions.insert(e["action"]);
  EXPECT_TRUE(actions.count("caption.accept"));
  EXPECT_TRUE(actions.count("caption.reject"));
  EXPECT_TRUE(actions.count("image.create"));
}

TEST(Handlers, ImportIsIdempotentWithPerLineResults) {
  LocalApp l;
  nlohmann::json up = {{"images", {olivia::test::b64(olivia::test::synthetic_frame(21)),
                                   olivia::test::b64(olivia::test::synthetic_frame(22))}}};
  auto u = body_json(call(*l.app, "POST", "/v1/images", up.dump()));
  const std::string sha = u["images"][0]["sha256"];
  const int id2 = u["images"][1]["id"];
  std::string jsonl = nlohmann::json{{"image_sha256", sha}, {"long", "l1"}, {"short", "s1"}, {"source", "operator:alice"}}.dump() +
                      "\n" + nlohmann::json{{"image_id", id2}, {"long", "l2"}, {"short", "s2"}}.dump() + "\n" +
                      "{not json\n" + nlohmann::json{{"image_id", 999}, {"long", "x"}, {"short", "y"}}.dump() + "\n";
  auto r = call(*l.app, "POST", "/v1/captions:import", jsonl, "", "application/x-ndjson");
  ASSERT_EQ(r.status, 201) << r.body;
  auto j = body_json(r);
  EXPECT_EQ(j["created"], 2);
  EXPECT_EQ(j["failed"], 2);
  EXPECT_EQ(j["results"][2]["error"]["code"], 400);
  EXPECT_EQ(j["results"][3]["error"]["code"], 404);
  auto again = body_json(call(*l.app, "POST", "/v1/captions:import", jsonl, "", "application/x-ndjson"));
  EXPECT_EQ(again["created"], 0);
  EXPECT_EQ(again["ok"], 2);
  auto exp = call(*l.app, "GET", "/v1/captions:export?status=accepted");
  EXPECT_EQ(exp.content_type, "application/x-ndjson");
  EXPECT_EQ(std::count(exp.body.begin(), exp.body.end(), '\n'), 2);
  EXPECT_NE(exp.body.find(sha), std::string::npos);
  EXPECT_NE(exp.body.find("operator:alice"), std::string::npos);
}

TEST(Handlers, ActivationSwapsAtomicallyAndRollsBack) {
  LocalApp l;
  // A second version registered by hand (as `olivia train` output would be).
  olivia::test::write_lite_model(l.dir / "data" / "models" / "v0002", 99);
  l.app->db().write([](store::Writer& c) {
    store::insert_model(c, {"v0002", "models/v0002", std::string("v0001"), {{"note", "hand"}}, false, ""});
  });
  auto held = l.app->models().current();  // an in-flight plan's reference
  auto a = call(*l.app, "POST", "/v1/models/v0002/activate");
  ASSERT_EQ(a.status, 200) << a.body;
  EXPECT_EQ(body_json(a)["previous"], "v0001");
  EXPECT_EQ(l.app->models().current()->version, "v0002");
  EXPECT_EQ(held->version, "v0001");  // the old model stays alive for whoever holds it
  auto p = body_json(call(*l.app, "POST", "/v1/plan", olivia::test::plan_body(5, false).dump()));
  EXPECT_EQ(p["model_version"], "v0002");
  auto models = body_json(call(*l.app, "GET", "/v1/models"));
  ASSERT_EQ(models["models"].size(), 2u);
  EXPECT_EQ(models["models"][1]["active"], true);
  EXPECT_EQ(call(*l.app, "POST", "/v1/models/v0001/activate").status, 200);  // rollback
  EXPECT_EQ(l.app->models().current()->version, "v0001");
  EXPECT_EQ(call(*l.app, "POST", "/v1/models/v0404/activate").status, 404);
  EXPECT_EQ(call(*l.app, "GET", "/v1/models/..%2Fetc").status, 404);
}

TEST(Handlers, JobParamsAreChecked) {
  LocalApp l;
  EXPECT_EQ(call(*l.app, "POST", "/v1/jobs", R"({"kind": "train", "params": {"epochs": 0}})").status, 400);
  EXPECT_EQ(call(*l.app, "POST", "/v1/jobs", R"({"kind": "train", "params": {"batch": "big"}})").status, 400);
  EXPECT_EQ(call(*l.app, "POST", "/v1/jobs", R"({"kind": "dance"})").status, 400);
  EXPECT_EQ(call(*l.app, "POST", "/v1/jobs", R"({"kind": "llu_update", "params": {"steps": "many"}})").status, 400);
}

TEST(Handlers, AdmissionGateRefusesPastItsQueue) {
  AdmissionGate g(1, 1);
  auto a = g.try_enter(std::chrono::milliseconds(10));
  ASSERT_TRUE(a);
  std::atomic<bool> got{false};
  std::thread waiter([&] {
    auto b = g.try_enter(std::chrono::milliseconds(2000));
    got = static_cast<bool>(b);
  });
  while (g.waiting() == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  EXPECT_FALSE(g.try_enter(std::chrono::milliseconds(10)));  // one running, one waiting: full
  { auto release = std::move(a); }
  waiter.join();
  EXPECT_TRUE(got);
  EXPECT_EQ(g.running(), 0);
}

// A freed slot goes to the oldest waiter: five requests queued in order enter in order.
TEST(Handlers, AdmissionGateServesWaitersInArrivalOrder) {
  AdmissionGate g(1, 8);
  auto first = g.try_enter(std::chrono::milliseconds(10));
  ASSERT_TRUE(first);
  std::mutex mu;
  std::vector<int> order;
  std::vector<std::thread> waiters;
  for (int i = 0; i < 5; ++i) {
    waiters.emplace_back([&, i] {
      auto t = g.try_enter(std::chrono::milliseconds(5000));
      std::lock_guard lock(mu);
      order.push_back(t ? i : -1);
    });
    while (g.waiting() < i + 1) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  { auto release = std::move(first); }
  for (auto& w : waiters) w.join();
  EXPECT_EQ(order, (std::vector<int>{0, 1, 2, 3, 4}));
  EXPECT_EQ(g.running(), 0);
  EXPECT_EQ(g.waiting(), 0);
}

// A waiter that gives up leaves the queue; the slot then goes to the next one.
TEST(Handlers, AdmissionGateWaiterThatTimesOutLeavesTheQueue) {
  AdmissionGate g(1, 4);
  auto first = g.try_enter(std::chrono::milliseconds(10));
  ASSERT_TRUE(first);
  EXPECT_FALSE(g.try_enter(std::chrono::milliseconds(20)));
  EXPECT_EQ(g.waiting(), 0);
  std::atomic<bool> got{false};
  std::thread waiter([&] { got = static_cast<bool>(g.try_enter(std::chrono::milliseconds(5000))); });
  while (g.waiting() == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  { auto release = std::move(first); }
  waiter.join();
  EXPECT_TRUE(got);
  EXPECT_EQ(g.running(), 0);
}

// Each ticket held names a slot no other held ticket has (CpuPin gives each slot its own
// CPU), whether it entered directly or was handed the slot by a release.
TEST(Handlers, AdmissionGateSlotsAreNeverShared) {
  AdmissionGate g(3, 64);
  std::array<std::atomic<bool>, 3> held{};
  std::atomic<int> bad{0}, entered{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&] {
      for (int i = 0; i < 200; ++i) {
        auto ticket = g.try_enter(std::chrono::milliseconds(5000));
        if (!ticket) continue;
        ++entered;
        const int s = ticket.slot();
        if (s < 0 || s >= 3 || held[static_cast<std::size_t>(s)].exchange(true)) {
          ++bad;
          continue;
        }
        std::this_thread::yield();
        held[static_cast<std::size_t>(s)] = false;
      }
    });
  }
  for (auto& t : threads) t.join();
  EXPECT_EQ(bad.load(), 0);
  EXPECT_EQ(entered.load(), 8 * 200);
  EXPECT_EQ(g.running(), 0);
  AdmissionGate full(1, 0);
  auto a = full.try_enter(std::chrono::milliseconds(1));
  EXPECT_EQ(a.slot(), 0);
  EXPECT_EQ(full.try_enter(std::chrono::milliseconds(1)).slot(), -1);  // refused: no slot
}

// A plan pins its thread to its slot's CPU while it computes and gives the thread its
// CPUs back afterwards (App::handle runs on the caller's thread here).
TEST(Handlers, PlanLeavesTheThreadsCpusAsItFoundThem) {
  LocalApp l;
  cpu_set_t before, after;
  ASSERT_EQ(pthread_getaffinity_np(pthread_self(), sizeof before, &before), 0);
  ASSERT_EQ(call(*l.app, "POST", "/v1/plan", olivia::test::plan_body(6, false).dump()).status, 200);
  ASSERT_EQ(pthread_getaffinity_np(pthread_self(), sizeof after, &after), 0);
  EXPECT_TRUE(CPU_EQUAL(&before, &after));
}

}  // namespace
}  // namespace olivia::server
