// olivia::client::Api: the typed calls. The service routes and the error contract
// run against the real daemon (ServerFixture on port 0); the v1 routes the daemon
// does not serve yet run against the API.md stand-in in fake_api.hpp.
#include <gtest/gtest.h>

#include <fstream>

// Eigen (through app.hpp) before httplib.h: httplib pulls in <resolv.h>, whose `_res`
// macro breaks Eigen's headers when they come second.
#include "olivia/server/app.hpp"
#include "../server/server_fixture.hpp"
#include "fake_api.hpp"
#include "olivia/client/api.hpp"

namespace {

using namespace olivia::client;

ClientConfig config_for(const std::string& url) {
  ClientConfig c;
  c.server = url;
  c.max_retries = 0;
  c.backoff = std::chrono::milliseconds(10);
  return c;
}

// ---- the real daemon --------------------------------------------------------------

TEST(ApiDaemon, HealthOpenapiAndTypedNotFound) {
  olivia::test::ServerFixture srv({}, /*load_model=*/false);
  Api api(config_for("127.0.0.1:" + std::to_string(srv.port())));
  EXPECT_EQ(api.health()["status"], "ok");
  auto spec = api.openapi();
  EXPECT_EQ(spec["openapi"].get<std::string>().substr(0, 2), "3.");
  EXPECT_TRUE(spec["paths"].contains("/readyz"));
  try {
    api.get_caption(123456);  // 404: no such route yet, or no such caption
    FAIL();
  } catch (const NotFoundError& e) {
    EXPECT_EQ(e.status(), 404);
    EXPECT_EQ(e.type(), "not_found");
    EXPECT_FALSE(std::string(e.what()).empty());
  }
}

TEST(ApiDaemon, ReadyWithoutAModelIsOverloaded503) {
  olivia::test::ServerFixture srv({}, /*load_model=*/false);
  Api api(config_for("http://127.0.0.1:" + std::to_string(srv.port())));
  try {
    api.ready();
    FAIL() << "ready without a model";
  } catch (const OverloadedError& e) {
    EXPECT_EQ(e.status(), 503);
    EXPECT_EQ(e.type(), "overloaded");
  }
}

TEST(ApiDaemon, TokensAreEnforcedAndSent) {
  olivia::test::TempDir dir("olivia-client-tokens");
  const std::string token = "olv_clienttest0123456789abcdef";
  {
    std::ofstream f(dir / "tokens");
    f << "operator tester " << token << "\n";
  }
  olivia::server::ServerConfig cfg;
  cfg.tokens_file = (dir / "tokens").string();
  olivia::test::ServerFixture srv(cfg, /*load_model=*/false);
  const std::string url = "http://127.0.0.1:" + std::to_string(srv.port());
  Api anon(config_for(url));
  EXPECT_EQ(anon.health()["status"], "ok");  // no role needed
  if (!anon.openapi()["paths"].contains("/v1/models")) {
    GTEST_SKIP() << "the daemon has no /v1/models route yet: 401 is checked against the stand-in";
  }
  EXPECT_THROW(anon.list_models(), UnauthorizedError);
  auto with = config_for(url);
  with.token = "olv_wrongwrongwrongwrongwrong";
  EXPECT_THROW(Api(with).list_models(), UnauthorizedError);
  with.token = token;
  EXPECT_NO_THROW(Api(with).list_models());
}

TEST(ApiStandIn, TokenIsSentAndA401IsTyped) {
  olivia::test::FakeApi fake;
  fake.required_token = "olv_standin0123456789";
  auto cfg = config_for(fake.url());
  EXPECT_THROW(Api(cfg).list_models(), UnauthorizedError);
  cfg.token = fake.required_token;
  EXPECT_EQ(Api(cfg).list_models().size(), 2u);
  EXPECT_EQ(fake.seen().back().authorization, "Bearer olv_standin0123456789");
}

// ---- the stand-in for routes in progress --------------------------------------------

TEST(ApiStandIn, PlanSendsTheContractBodyAndParsesTheAnswer) {
  olivia::test::FakeApi fake;
  Api api(config_for(fake.url()));
  PlanRequest req;
  req.image = std::string("\x89PNG\r\n\x1a\nfake", 12);
  req.lidar = Lidar::from_points({{1.0f, 2.0f, 0.5f}, {3.0f, -1.0f, 0.2f}});
  req.goal = {4.0, 0.5, 0.25};
  req.robot_id = "jackal-3";
  auto r = api.plan(req);
  ASSERT_EQ(r.trajectories.size(), 5u);
  EXPECT_EQ(r.trajectories[0].poses.size(), 11u);
  EXPECT_EQ(r.selected, 2);
  EXPECT_DOUBLE_EQ(r.v, 0.42);
  EXPECT_DOUBLE_EQ(r.omega, -0.1);
  EXPECT_EQ(r.context.caption_id.value(), 3);
  EXPECT_EQ(r.image_id.value(), 5521);
  EXPECT_DOUBLE_EQ(r.timing_ms.at("total"), 5.0);
  EXPECT_DOUBLE_EQ(r.raw["echo_goal"]["phi"].get<double>(), 0.25);
  EXPECT_EQ(r.raw["echo_lidar"]["points"][1][0].get<double>(), 3.0);
  auto body = nlohmann::json::parse(fake.seen().back().body);
  EXPECT_EQ(base64_decode(body["image"].get<std::string>()), req.image);
  EXPECT_EQ(body["robot_id"], "jackal-3");
  EXPECT_TRUE(body["store"].get<bool>());
}

TEST(ApiStandIn, LidarFilesPickTheirWireFormat) {
  olivia::test::TempDir dir("olivia-client-lidar");
  {
    std::ofstream f(dir / "scan.bin", std::ios::binary);
    float xyz[6] = {1, 2, 3, 4, 5, 6};
    f.write(reinterpret_cast<const char*>(xyz), sizeof xyz);
    std::ofstream(dir / "scan.json") << "{\"points\": [[1,2,3],[4,5,6]]}";
    std::ofstream(dir / "bad.bin") << "12345";
  }
  auto raw = Lidar::from_file((dir / "scan.bin").string());
  EXPECT_EQ(raw.to_json()["format"], "xyz_f32");
  EXPECT_EQ(base64_decode(raw.to_json()["data"].get<std::string>()).size(), 24u);
  auto pts = Lidar::from_file((dir / "scan.json").string());
  EXPECT_EQ(pts.to_json()["points"].size(), 2u);
  EXPECT_THROW(Lidar::from_file((dir / "bad.bin").string()), olivia::Error);
  EXPECT_THROW(Lidar::from_file((dir / "missing.pcd").string()), olivia::Error);
}

TEST(ApiStandIn, CurationCalls) {
  olivia::test::FakeApi fake;
  Api api(config_for(fake.url()));
  ListOptions buffered;
  buffered.filters["status"] = "buffered";
  auto images = api.list_images(buffered);
  ASSERT_EQ(images.items.size(), 1u);
  EXPECT_EQ(images.items[0].id, 2);
  EXPECT_EQ(images.next_cursor, "");
  EXPECT_EQ(fake.seen().back().path, "/v1/images");

  auto up = api.upload_images({{std::string("\xff\xd8\xff\xe0jpeg", 8), "a.jpg", "jackal-9"}});
  ASSERT_EQ(up.size(), 1u);
  EXPECT_EQ(up[0].mime, "image/jpeg");
  EXPECT_EQ(up[0].robot_id.value(), "jackal-9");
  EXPECT_EQ(up[0].raw["filename"], "a.jpg");

  EXPECT_THROW(api.get_image(99), NotFoundError);

  ListOptions pending;
  pending.limit = 2;
  pending.filters["status"] = "pending";
  auto page = api.list_captions(pending);
  ASSERT_EQ(page.items.size(), 2u);
  EXPECT_EQ(page.next_cursor, "2");
  pending.cursor = page.next_cursor;
  auto rest = api.list_captions(pending);
  ASSERT_EQ(rest.items.size(), 1u);
  EXPECT_EQ(rest.items[0].id, 3);

  auto c = api.get_caption(1);
  EXPECT_EQ(c.source, "teacher:gpt-4o");
  ASSERT_EQ(c.revisions.size(), 1u);
  auto accepted = api.accept_caption(1);
  EXPECT_EQ(accepted.status, "accepted");
  CaptionPatch edit;
  edit.long_text = "A long edit";
  edit.short_text = "veer left";
  auto edited = api.patch_caption(2, edit);
  EXPECT_EQ(edited.long_text, "A long edit");
  EXPECT_EQ(edited.status, "pending");
  EXPECT_EQ(nlohmann::json::parse(fake.seen().back().body),
            (nlohmann::json{{"long", "A long edit"}, {"short", "veer left"}}));

  auto imp = api.import_captions("{\"image_id\": 1, \"long\": \"l\", \"short\": \"s\"}\nnot json\n");
  EXPECT_EQ(imp.ok, 1);
  EXPECT_EQ(imp.failed, 1);
  EXPECT_EQ(imp.lines[1].line, 2);
  EXPECT_NE(imp.lines[1].error.find("not a caption"), std::string::npos);
  EXPECT_EQ(fake.seen().back().content_type, "application/x-ndjson");

  auto jsonl = api.export_captions();
  EXPECT_EQ(std::count(jsonl.begin(), jsonl.end(), '\n'), 3);
}

TEST(ApiStandIn, JobsAndModels) {
  olivia::test::FakeApi fake;
  Api api(config_for(fake.url()));
  auto job = api.create_job("llu_update");
  EXPECT_EQ(job.id, 7);
  EXPECT_EQ(job.state, "queued");
  EXPECT_THROW(api.create_job("nonsense"), InvalidRequestError);
  auto jobs = api.list_jobs();
  ASSERT_EQ(jobs.items.size(), 1u);
  EXPECT_DOUBLE_EQ(jobs.items[0].progress, 0.5);

  std::vector<double> seen;
  auto final_job = api.watch_job(7, [&](const JobEvent& e) {
    EXPECT_EQ(e.event, "progress");
    if (e.job) seen.push_back(e.job->progress);
    return true;
  });
  EXPECT_EQ(seen, (std::vector<double>{0.25, 0.5, 0.75, 1.0}));
  EXPECT_EQ(final_job.state, "succeeded");
  EXPECT_THROW(api.watch_job(8, [](const JobEvent&) { return true; }), NotFoundError);

  auto models = api.list_models();
  ASSERT_EQ(models.size(), 2u);
  EXPECT_TRUE(models[0].active);
  EXPECT_EQ(models[1].parent.value(), "v0001");
  auto m = api.activate_model("v0002");
  EXPECT_TRUE(m.active);
  EXPECT_FALSE(api.list_models()[0].active);
  EXPECT_THROW(api.activate_model("v9999"), NotFoundError);
}

}  // namespace
