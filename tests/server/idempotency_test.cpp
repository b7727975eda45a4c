// Idempotency-Key over the real server (issue 17, item 10): the same key and request
// answered once from the store, whatever the retries; another request with the key
// refused; no key, no memory; keys per caller; errors not remembered; the memory
// surviving a restart. Then the bounds (in progress, per-caller cap, window) against
// the store directly.
#include "sql.hpp"  // a reservation left behind, written as the stopped process had
#include "olivia/server/idempotency.hpp"

#include <gtest/gtest.h>

#include "daemon_helpers.hpp"
#include "server_fixture.hpp"

namespace olivia::server {
namespace {

using nlohmann::json;

ServerConfig lite_config(const olivia::test::TempDir& models) {
  ServerConfig cfg;
  cfg.model_dir = olivia::test::write_lite_model(models / "v0001", 7, {"keep right", "stop and wait"}).string();
  cfg.llu_batch = 1000;  // no automatic llu_update
  return cfg;
}

httplib::Client as(const olivia::test::ServerFixture& f, const std::string& token) {
  auto c = f.client();
  c.set_bearer_token_auth(token.c_str());
  return c;
}

httplib::Headers key(const std::string& k) { return {{"Idempotency-Key", k}}; }

std::int64_t upload_one(httplib::Client& c, std::uint64_t seed) {
  json up = {{"images", {olivia::test::b64(olivia::test::synthetic_frame(seed))}}};
  auto r = c.Post("/v1/images", up.dump(), "application/json");
  EXPECT_EQ(r->status, 201) << r->body;
  return json::parse(r->body)["images"][0]["id"].get<std::int64_t>();
}

std::size_t captions_of(httplib::Client& c, std::int64_t image_id) {
  return json::parse(c.Get(("/v1/captions?image_id=" + std::to_string(image_id)).c_str())->body)["captions"].size();
}

class IdempotencyDaemon : public ::testing::Test {
 protected:
  olivia::test::TempDir models;
  olivia::test::ServerFixture f{lite_config(models), true,
                                {{Role::kOperator, "alice"}, {Role::kOperator, "bob"}, {Role::kAdmin, "root"}}};
  httplib::Client alice = as(f, f.token("alice"));
  httplib::Client bob = as(f, f.token("bob"));
};

TEST_F(IdempotencyDaemon, TheSameKeyAndRequestIsDoneOnceAndAnsweredAlike) {
  const auto img = upload_one(alice, 1);
  const std::string path = "/v1/images/" + std::to_string(img) + "/captions";
  const std::string body = R"({"long": "Two people ahead in a narrow corridor; keep right.", "short": "keep right"})";
  auto first = alice.Post(path.c_str(), key("caption-7f3a"), body, "application/json");
  auto second = alice.Post(path.c_str(), key("caption-7f3a"), body, "application/json");
  ASSERT_EQ(first->status, 201) << first->body;
  EXPECT_EQ(second->status, 201) << second->body;
  EXPECT_EQ(second->body, first->body);
  EXPECT_FALSE(first->has_header("Idempotent-Replayed"));
  EXPECT_EQ(second->get_header_value("Idempotent-Replayed"), "true");
  EXPECT_EQ(captions_of(alice, img), 1u);

  // A job: one created, the retry answered the first answer (not 409 for a duplicate).
  auto j1 = alice.Post("/v1/jobs", key("job-1"), R"({"kind": "rebuild_bank"})", "application/json");
  auto j2 = alice.Post("/v1/jobs", key("job-1"), R"({"kind": "rebuild_bank"})", "application/json");
  ASSERT_EQ(j1->status, 201) << j1->body;
  EXPECT_EQ(j2->status, 201) << j2->body;
  EXPECT_EQ(j2->body, j1->body);
  EXPECT_EQ(json::parse(alice.Get("/v1/jobs?kind=rebuild_bank")->body)["jobs"].size(), 1u);

  // A multipart upload: each try has a new boundary, the same parts.
  httplib::MultipartFormDataItems items = {{"image", olivia::test::synthetic_frame(2), "f.png", "image/png"}};
  auto u1 = alice.Post("/v1/images", key("upload-1"), items);
  auto u2 = alice.Post("/v1/images", key("upload-1"), items);
  ASSERT_EQ(u1->status, 201) << u1->body;
  EXPECT_EQ(u2->status, 201) << u2->body;  // not 200 "already stored": the first answer
  EXPECT_EQ(u2->body, u1->body);
  EXPECT_EQ(u2->get_header_value("Idempotent-Replayed"), "true");
}

TEST_F(IdempotencyDaemon, AKeyUsedForAnotherRequestIsRefused) {
  const auto img = upload_one(alice, 3);
  const std::string path = "/v1/images/" + std::to_string(img) + "/captions";
  ASSERT_EQ(alice.Post(path.c_str(), key("k-1"), R"({"long": "An open hall.", "short": "go"})", "application/json")->status,
            201);
  auto other = alice.Post(path.c_str(), key("k-1"), R"({"long": "An open hall, a cart.", "short": "go"})",
                          "application/json");
  EXPECT_EQ(other->status, 422) << other->body;
  EXPECT_EQ(json::parse(other->body)["error"]["type"], "idempotency_key_reused");
  auto other_route = alice.Post("/v1/jobs", key("k-1"), R"({"kind": "rebuild_bank"})", "application/json");
  EXPECT_EQ(other_route->status, 422) << other_route->body;
  EXPECT_EQ(captions_of(alice, img), 1u);
  EXPECT_TRUE(json::parse(alice.Get("/v1/jobs")->body)["jobs"].empty());
}

TEST_F(IdempotencyDaemon, WithoutAKeyEveryRequestIsDone) {
  const auto img = upload_one(alice, 4);
  const std::string path = "/v1/images/" + std::to_string(img) + "/captions";
  const std::string body = R"({"long": "A person waits by the door.", "short": "yield"})";
  auto a = alice.Post(path.c_str(), body, "application/json");
  auto b = alice.Post(path.c_str(), body, "application/json");
  EXPECT_EQ(a->status, 201);
  EXPECT_EQ(b->status, 201);
  EXPECT_NE(json::parse(a->body)["id"], json::parse(b->body)["id"]);
  EXPECT_EQ(captions_of(alice, img), 2u);
}

TEST_F(IdempotencyDaemon, KeysBelongToTheirCallerAndErrorsAreNotRemembered) {
  const auto img = upload_one(alice, 5);
  const std::string path = "/v1/images/" + std::to_string(img) + "/captions";
  const std::string body = R"({"long": "A group blocks the left side.", "short": "pass right"})";
  auto a = alice.Post(path.c_str(), key("shared-key"), body, "application/json");
  auto b = bob.Post(path.c_str(), key("shared-key"), body, "application/json");
  ASSERT_EQ(a->status, 201) << a->body;
  ASSERT_EQ(b->status, 201) << b->body;
  EXPECT_FALSE(b->has_header("Idempotent-Replayed"));
  EXPECT_EQ(json::parse(b->body)["source"], "operator:bob");
  EXPECT_EQ(captions_of(alice, img), 2u);

  // A refused request leaves its key free: the corrected request with it runs.
  auto bad = alice.Post(path.c_str(), key("fix-me"), R"({"long": "", "short": "x"})", "application/json");
  EXPECT_EQ(bad->status, 400);
  auto fixed = alice.Post(path.c_str(), key("fix-me"), R"({"long": "A lift door opens.", "short": "wait"})",
                          "application/json");
  EXPECT_EQ(fixed->status, 201) << fixed->body;
  EXPECT_EQ(captions_of(alice, img), 3u);

  // POST /v1/tokens ignores the key (its answer holds a secret the daemon never stores);
  // the unique name refuses the second token.
  auto root = as(f, f.token("root"));
  const std::string tok = R"({"role": "robot", "name": "jackal-9"})";
  EXPECT_EQ(root.Post("/v1/tokens", key("tok-1"), tok, "application/json")->status, 201);
  EXPECT_EQ(root.Post("/v1/tokens", key("tok-1"), tok, "application/json")->status, 409);
}

TEST_F(IdempotencyDaemon, KeysMustBePrintableAsciiUpTo255) {
  const auto img = upload_one(alice, 6);
  const std::string path = "/v1/images/" + std::to_string(img) + "/captions";
  const std::string body = R"({"long": "A narrow doorway.", "short": "slow down"})";
  auto too_long = alice.Post(path.c_str(), key(std::string(256, 'k')), body, "application/json");
  EXPECT_EQ(too_long->status, 400) << too_long->body;
  EXPECT_NE(json::parse(too_long->body)["error"]["message"].get<std::string>().find("Idempotency-Key"),
            std::string::npos);
  EXPECT_EQ(alice.Post(path.c_str(), key(std::string(255, 'k')), body, "application/json")->status, 201);
  // Bytes outside 0x20-0x7e, through App::handle (an HTTP library may refuse to send them).
  for (const std::string& bad : {std::string("caf\xc3\xa9"), std::string("tab\there"), std::string("del\x7f")}) {
    Request r;
    r.method = "POST";
    r.path = path;
    r.body = body;
    r.headers.emplace("content-type", "application/json");
    r.headers.emplace("authorization", "Bearer " + f.token("alice"));
    r.headers.emplace("host", "127.0.0.1");
    r.headers.emplace("idempotency-key", bad);
    EXPECT_EQ(f.app().handle(r).status, 400) << bad;
  }
  EXPECT_EQ(captions_of(alice, img), 1u);
}

TEST(Idempotency, RememberedAnswersSurviveARestart) {
  olivia::test::TempDir models, data;
  auto cfg = lite_config(models);
  cfg.data_dir = (data / "var").string();
  std::string first_body, path;
  const std::string body = R"({"long": "People queue at the lift.", "short": "wait"})";
  {
    olivia::test::ServerFixture f(cfg);
    auto c = f.client();
    path = "/v1/images/" + std::to_string(upload_one(c, 8)) + "/captions";
    auto r = c.Post(path.c_str(), key("restart-1"), body, "application/json");
    ASSERT_EQ(r->status, 201) << r->body;
    first_body = r->body;
  }
  olivia::test::ServerFixture f(cfg);
  auto c = f.client();
  auto again = c.Post(path.c_str(), key("restart-1"), body, "application/json");
  EXPECT_EQ(again->status, 201);
  EXPECT_EQ(again->body, first_body);
  EXPECT_EQ(again->get_header_value("Idempotent-Replayed"), "true");
  EXPECT_EQ(json::parse(c.Get("/v1/captions")->body)["captions"].size(), 1u);
}

// ---- the bounds, against the store directly -------------------------------------------

Request keyed(const std::string& k, const std::string& body, const std::string& actor = "alice") {
  Request r;
  r.method = "POST";
  r.path = "/v1/jobs";
  r.body = body;
  r.actor = actor;
  r.headers.emplace("content-type", "application/json");
  r.headers.emplace("idempotency-key", k);
  return r;
}

const Route kJobs{"POST", "/v1/jobs", Role::kOperator, "jobs_create", nullptr};

TEST(Idempotency, ASecondRequestWhileTheFirstRunsIsToldToWait) {
  olivia::test::TempDir dir;
  store::Database db(dir / "olivia.db");
  const auto req = keyed("slow", "{}");
  int runs = 0;
  Response inner;
  auto outer = with_idempotency(db, req, kJobs, [&] {
    ++runs;
    inner = with_idempotency(db, req, kJobs, [&] {
      ++runs;
      return Response::json({{"n", runs}}, 201);
    });
    return Response::json({{"n", runs}}, 201);
  });
  EXPECT_EQ(runs, 1);
  EXPECT_EQ(outer.status, 201);
  EXPECT_EQ(inner.status, 409);
  EXPECT_EQ(json::parse(inner.body)["error"]["type"], "idempotency_key_in_progress");
  bool retry_after = false;
  for (const auto& [k, v] : inner.headers) retry_after = retry_after || (k == "Retry-After" && v == "1");
  EXPECT_TRUE(retry_after);
  // Once it ended, its answer.
  auto later = with_idempotency(db, req, kJobs, [&] { return Response::json({{"n", ++runs}}, 201); });
  EXPECT_EQ(later.body, outer.body);
  EXPECT_EQ(runs, 1);
  // A reservation left by a process that stopped mid-request is forgotten at start-up.
  db.write([](store::Writer& w) {
    store::sql(w).exec("INSERT INTO idempotency_keys(principal, key, fingerprint, created_at) VALUES ('alice', 'gone', 'x', 1e12)");
  });
  forget_unfinished_idempotent_requests(db);
  auto retried = with_idempotency(db, keyed("gone", "{}"), kJobs, [&] { return Response::json({{"n", ++runs}}, 201); });
  EXPECT_EQ(retried.status, 201);
  EXPECT_EQ(runs, 2);
}

TEST(Idempotency, EachCallerKeepsItsNewestKeysWithinTheWindow) {
  olivia::test::TempDir dir;
  store::Database db(dir / "olivia.db");
  IdempotencyLimits limits;
  limits.per_principal = 2;
  int runs = 0;
  auto send = [&](const std::string& k, const std::string& actor = "alice") {
    return with_idempotency(db, keyed(k, "{}", actor), kJobs, [&] { return Response::json({{"n", ++runs}}, 201); },
                            limits);
  };
  send("a");
  send("b");
  send("z", "bob");  // another caller's keys do not count against alice's
  send("c");         // alice's third: "a" is forgotten
  EXPECT_EQ(runs, 4);
  send("b");
  send("c");
  EXPECT_EQ(runs, 4);
  send("a");
  EXPECT_EQ(runs, 5);
  send("z", "bob");
  EXPECT_EQ(runs, 5);
  // Past the window every key is forgotten.
  limits.window_s = -1;
  send("c");
  EXPECT_EQ(runs, 6);
  // Answers that are not 2xx are not kept; nor are answers over the size bound.
  limits = {};
  auto err = [&](const std::string& k) {
    return with_idempotency(db, keyed(k, "{}"), kJobs, [&] {
      ++runs;
      return error_response(409, "conflict", "busy");
    });
  };
  err("e");
  err("e");
  EXPECT_EQ(runs, 8);
  limits.max_answer_bytes = 4;
  send("big");
  send("big");
  EXPECT_EQ(runs, 10);
}

}  // namespace
}  // namespace olivia::server
