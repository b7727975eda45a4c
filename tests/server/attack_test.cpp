// What attacking the daemon found (issue "What attacking it found"), each step sent
// exactly as it was reproduced, and the answer it must now get. Through App::handle
// (no sockets) unless the step is about the socket layer.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <thread>

#include "daemon_helpers.hpp"
#include "raw_socket.hpp"
#include "server_fixture.hpp"
#include "sql.hpp"  // counts read from the file, not through the code under test
#include "olivia/model/pipeline.hpp"
#include "olivia/server/auth.hpp"
#include "olivia/store/records.hpp"

namespace olivia::server {
namespace {

using olivia::test::body_json;
using olivia::test::call;

struct Daemon {
  olivia::test::TempDir dir{"olivia-attack"};
  std::unique_ptr<App> app;
  std::map<std::string, std::string> tokens;
  // `with_tokens` (role, name) exist in the store before the daemon starts.
  explicit Daemon(const std::vector<std::pair<Role, std::string>>& with_tokens = {}, ServerConfig c = {}) {
    olivia::test::write_lite_model(dir / "v0001", 7);
    c.data_dir = (dir / "data").string();
    c.model_dir = (dir / "v0001").string();
    std::filesystem::create_directories(c.data_dir);
    if (!with_tokens.empty()) {
      store::Database db(std::filesystem::path(c.data_dir) / "olivia.db");
      for (const auto& [role, name] : with_tokens) tokens[name] = TokenAuth::create(db, role, name);
    }
    app = std::make_unique<App>(c);
    app->start_model_load();
    app->wait_model_load();
  }
  std::filesystem::path db_file() const { return dir / "data" / "olivia.db"; }
};

// Step 2: revoking the only admin token through the API switched authentication off.
TEST(Attack, RevokingTheLastAdminTokenThroughTheApiIsRefused) {
  Daemon d({{Role::kAdmin, "only"}});
  const auto& admin = d.tokens["only"];
  auto r = call(*d.app, "DELETE", "/v1/tokens/only", "", admin);
  EXPECT_EQ(r.status, 409) << r.body;
  EXPECT_EQ(body_json(r)["error"]["type"], "conflict");
  // Still required, and the admin token still works.
  EXPECT_EQ(call(*d.app, "GET", "/v1/tokens").status, 401);
  EXPECT_EQ(call(*d.app, "GET", "/v1/tokens", "", admin).status, 200);
  // With a second admin, the first can go; the mode stays "tokens required".
  auto created = call(*d.app, "POST", "/v1/tokens", R"({"role": "admin", "name": "second"})", admin);
  ASSERT_EQ(created.status, 201) << created.body;
  const std::string second = body_json(created)["token"];
  EXPECT_EQ(call(*d.app, "DELETE", "/v1/tokens/only", "", admin).status, 200);
  EXPECT_EQ(call(*d.app, "GET", "/v1/tokens", "", admin).status, 401);  // revoked: at once
  EXPECT_EQ(call(*d.app, "GET", "/v1/tokens").status, 401);
  EXPECT_EQ(call(*d.app, "POST", "/v1/tokens", R"({"role": "admin", "name": "anyone"})").status, 401);
  EXPECT_EQ(call(*d.app, "GET", "/v1/tokens", "", second).status, 200);
}

// Step 2, the other half: with no live token left (revoked on the host), a daemon that
// required tokens answers 401, never falls open.
TEST(Attack, AuthRequiredWithNoLiveTokenAnswers401) {
  Daemon d({{Role::kAdmin, "only"}});
  {
    store::Database other(d.db_file());  // another process's connection, as the CLI has
    ASSERT_TRUE(TokenAuth::revoke(other, "only"));
  }
  d.app->auth().reload();
  EXPECT_TRUE(d.app->auth().enabled());
  EXPECT_EQ(call(*d.app, "GET", "/v1/tokens").status, 401);
  EXPECT_EQ(call(*d.app, "POST", "/v1/tokens", R"({"role": "admin", "name": "x"})").status, 401);
  EXPECT_EQ(call(*d.app, "POST", "/v1/models/v0001/activate").status, 401);
  EXPECT_EQ(call(*d.app, "GET", "/v1/tokens", "", d.tokens["only"]).status, 401);
}

// A loopback daemon started without tokens stays open for its life: a token created
// through the API (by a page the operator visited, say) does not lock the operator out.
TEST(Attack, TheModeIsDecidedAtStartUp) {
  Daemon d;
  EXPECT_FALSE(d.app->auth().enabled());
  auto created = call(*d.app, "POST", "/v1/tokens", R"({"role": "admin", "name": "late"})");
  ASSERT_EQ(created.status, 201) << created.body;
  EXPECT_NE(body_json(created)["note"].get<std::string>().find("restarts"), std::string::npos);
  EXPECT_FALSE(d.app->auth().enabled());
  EXPECT_EQ(call(*d.app, "GET", "/v1/tokens").status, 200);
}

// Step 4: `oliviad token revoke` (another process's write to the store) did not revoke.
TEST(Attack, RevocationOnTheHostTakesEffectWithinTheRefreshInterval) {
  Daemon d({{Role::kAdmin, "root"}, {Role::kRobot, "jackal"}});
  const auto& robot = d.tokens["jackal"];
  ASSERT_EQ(call(*d.app, "GET", "/v1/models", "", robot).status, 200);
  {
    store::Database other(d.db_file());
    ASSERT_TRUE(TokenAuth::revoke(other, "jackal"));
  }
  const auto t0 = std::chrono::steady_clock::now();
  int status = 200;
  while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(5)) {
    status = call(*d.app, "GET", "/v1/models", "", robot).status;
    if (status == 401) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(status, 401);
  // The bound is the refresh interval (1 s); 3 s leaves room for a loaded machine.
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(3));
  // A token created on the host is accepted the same way, without a restart.
  std::string fresh;
  {
    store::Database other(d.db_file());
    fresh = TokenAuth::create(other, Role::kRobot, "jackal-2");
  }
  std::this_thread::sleep_for(TokenAuth::kRefresh + std::chrono::milliseconds(100));
  EXPECT_EQ(call(*d.app, "GET", "/v1/models", "", fresh).status, 200);
}

// Step 4, names: the CLI created names the API could not revoke.
TEST(Attack, TokenNamesAreCheckedForEveryWriter) {
  olivia::test::TempDir dir("olivia-attack-names");
  store::Database db(dir / "olivia.db");
  for (const std::string& bad : std::vector<std::string>{"a/b", "../..", "two\nlines", "", std::string(65, 'x'), "sp ace"}) {
    EXPECT_THROW(TokenAuth::create(db, Role::kAdmin, bad), Error) << bad;
  }
  EXPECT_NO_THROW(TokenAuth::create(db, Role::kAdmin, "ops@site-1.a_b"));
  EXPECT_EQ(db.read([](store::Reader& c) { return store::list_tokens(c, false); }).size(), 1u);
}

// Step 3: params nested 50,000 deep killed the process (stack overflow in dump).
TEST(Attack, DeeplyNestedJsonIsRefusedBeforeParsing) {
  Daemon d;
  for (int depth : {50000, 100000}) {
    const std::string body = R"({"kind": "rebuild_bank", "params": {"x": )" + std::string(depth, '[') +
                             std::string(depth, ']') + "}}";
    auto r = call(*d.app, "POST", "/v1/jobs", body);
    EXPECT_EQ(r.status, 400) << depth;
    EXPECT_NE(body_json(r)["error"]["message"].get<std::string>().find("nested deeper than"), std::string::npos)
        << r.body;
    // The cross-site text/plain variant is not even parsed now (issue 17: JSON bodies
    // only as application/json).
    EXPECT_EQ(call(*d.app, "POST", "/v1/jobs", body, "", "text/plain").status, 415) << depth;
  }
  // At the limit it is an ordinary body.
  const std::string ok = R"({"kind": "rebuild_bank", "params": {"x": )" + std::string(60, '[') +
                         std::string(60, ']') + "}}";
  EXPECT_EQ(call(*d.app, "POST", "/v1/jobs", ok).status, 201);
  EXPECT_EQ(call(*d.app, "GET", "/healthz").status, 200);
}

// Step 5: two daemons on one --data both started.
TEST(Attack, ASecondDaemonOnTheSameDataDirectoryRefusesToStart) {
  Daemon d;
  ServerConfig c;
  c.data_dir = (d.dir / "data").string();
  c.model_dir = (d.dir / "v0001").string();
  try {
    App second(c);
    FAIL() << "a second App started on the same data directory";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kConflict);
    EXPECT_NE(std::string(e.what()).find("in use by another oliviad"), std::string::npos) << e.what();
  }
  d.app.reset();  // the lock goes with the daemon
  EXPECT_NO_THROW(App third(c));
}

// Sets every float of the tensors whose name starts with `prefix` to NaN (the header,
// shapes and dtypes stay valid).
void poison_tensors(const std::filesystem::path& file, const std::string& prefix) {
  std::string bytes = olivia::test::read_file(file);
  std::uint64_t n = 0;
  std::memcpy(&n, bytes.data(), 8);
  const auto header = nlohmann::json::parse(bytes.substr(8, n));
  int poisoned = 0;
  for (const auto& [name, info] : header.items()) {
    if (name.rfind(prefix, 0) != 0) continue;
    const auto begin = info["data_offsets"][0].get<std::size_t>(), end = info["data_offsets"][1].get<std::size_t>();
    const float nan = std::nanf("");
    for (std::size_t off = begin; off < end; off += 4) std::memcpy(&bytes[8 + n + off], &nan, 4);
    ++poisoned;
  }
  ASSERT_GT(poisoned, 0) << "no tensor named " << prefix << "*";
  olivia::test::write_file(file, bytes);
}

// Step 6: a version with NaN TPN/TSM weights activated and served null commands.
TEST(Attack, AVersionWithNonFiniteWeightsNeitherActivatesNorServes) {
  Daemon d;
  const auto dir = d.dir / "data" / "models" / "v0002";
  olivia::test::write_lite_model(dir, 99);
  poison_tensors(dir / "model.safetensors", "tpn.");
  d.app->db().write([](store::Writer& c) {
    store::insert_model(c, {"v0002", "models/v0002", std::string("v0001"), {{"note", "poisoned"}}, false, ""});
  });
  auto a = call(*d.app, "POST", "/v1/models/v0002/activate");
  EXPECT_EQ(a.status, 409) << a.body;
  EXPECT_NE(a.body.find("non-finite"), std::string::npos) << a.body;
  EXPECT_EQ(d.app->models().current()->version, "v0001");
  auto p = call(*d.app, "POST", "/v1/plan", olivia::test::plan_body(3, false).dump());
  ASSERT_EQ(p.status, 200) << p.body;
  EXPECT_TRUE(body_json(p)["control"]["v"].is_number());
}

TEST(Attack, PlanOutputsWithNonFiniteNumbersAreDetected) {
  model::PlanResult out;
  out.image_embedding = model::RowVec::Zero(1, 4);
  model::ScoredTrajectory t;
  t.poses = {{0, 0, 0}, {0.5, 0, 0}};
  t.probability = 0.5f;
  out.trajectories.push_back(t);
  EXPECT_TRUE(plan_finite(out));
  for (int k = 0; k < 6; ++k) {
    model::PlanResult bad = out;
    const double nan = std::nan("");
    if (k == 0) bad.command.v = nan;
    if (k == 1) bad.command.omega = std::numeric_limits<double>::infinity();
    if (k == 2) bad.trajectories[0].poses[1][1] = nan;
    if (k == 3) bad.trajectories[0].probability = std::nanf("");
    if (k == 4) bad.caption_similarity = std::nanf("");
    if (k == 5) bad.image_embedding(0, 2) = std::numeric_limits<float>::infinity();
    EXPECT_FALSE(plan_finite(bad)) << k;
  }
}

// Step 8, each of the smaller findings.
TEST(Attack, BankRebuildsDoNotQueueWithoutLimit) {
  Daemon d;
  auto pending = [&] {
    return d.app->db().read([](store::Reader& r) {
      auto st = store::sql(r).prepare(
          "SELECT COUNT(*) FROM jobs WHERE kind = 'rebuild_bank' AND state IN ('queued', 'running')");
      st.step();
      return st.col_int(0);
    });
  };
  const auto first = call(*d.app, "POST", "/v1/bank:rebuild");
  ASSERT_EQ(first.status, 202) << first.body;
  int refused = 0;
  for (int i = 0; i < 20; ++i) {
    const int status = call(*d.app, "POST", "/v1/bank:rebuild").status;
    EXPECT_TRUE(status == 202 || status == 409) << status;
    refused += status == 409;
    EXPECT_LE(pending(), 1);  // never more than one queued or running, however fast they finish
  }
  EXPECT_GT(refused, 0);
}

TEST(Attack, AnImportPastTheLineCapStoresNothing) {
  Daemon d;
  auto up = call(*d.app, "POST", "/v1/images",
                 nlohmann::json{{"image", olivia::test::b64(olivia::test::synthetic_frame(4))}}.dump());
  ASSERT_EQ(up.status, 201) << up.body;
  const auto id = body_json(up)["images"][0]["id"].get<std::int64_t>();
  std::string jsonl;
  for (int i = 0; i < 100001; ++i) {
    jsonl += R"({"image_id": )" + std::to_string(id) + R"(, "long": "line )" + std::to_string(i) +
             R"(", "short": "s"})" + "\n";
  }
  auto r = call(*d.app, "POST", "/v1/captions:import", jsonl, "", "application/x-ndjson");
  EXPECT_EQ(r.status, 400) << r.body.substr(0, 200);
  EXPECT_NE(r.body.find("nothing was imported"), std::string::npos);
  EXPECT_EQ(body_json(call(*d.app, "GET", "/v1/captions"))["captions"].size(), 0u);
}

TEST(Attack, ACaptionCannotClaimAnotherOperator) {
  Daemon d({{Role::kOperator, "alice"}, {Role::kAdmin, "root"}});
  auto up = call(*d.app, "POST", "/v1/images",
                 nlohmann::json{{"image", olivia::test::b64(olivia::test::synthetic_frame(5))}}.dump(), d.tokens["alice"]);
  ASSERT_EQ(up.status, 201) << up.body;
  const auto path = "/v1/images/" + std::to_string(body_json(up)["images"][0]["id"].get<std::int64_t>()) + "/captions";
  auto as = [&](const std::string& source) {
    return call(*d.app, "POST", path,
                nlohmann::json{{"long", "a person on the left " + source}, {"short", "left"}, {"source", source}}.dump(),
                d.tokens["alice"]);
  };
  EXPECT_EQ(as("operator:bob").status, 403);
  EXPECT_EQ(as("operator:alice").status, 201);
  EXPECT_EQ(as("teacher:gpt-4o").status, 201);  // an offline teacher's caption, uploaded by alice
  auto own = call(*d.app, "POST", path, R"({"long": "default source", "short": "s"})", d.tokens["alice"]);
  ASSERT_EQ(own.status, 201);
  EXPECT_EQ(body_json(own)["source"], "operator:alice");
}

TEST(Attack, ApiAnswersSayNosniff) {
  Daemon d;
  for (const char* path : {"/healthz", "/v1/models", "/v1/nope"}) {
    auto r = call(*d.app, "GET", path);
    const bool has = std::any_of(r.headers.begin(), r.headers.end(), [](const auto& h) {
      return h.first == "X-Content-Type-Options" && h.second == "nosniff";
    });
    EXPECT_TRUE(has) << path;
  }
}

TEST(Attack, AnUnwritableBlobStoreIsNotReady) {
  Daemon d;
  EXPECT_EQ(call(*d.app, "GET", "/readyz").status, 200);
  const auto blobs = d.dir / "data" / "blobs";
  std::filesystem::remove_all(blobs);
  olivia::test::write_file(blobs, "not a directory");  // as root, permission bits would not stop writes
  std::this_thread::sleep_for(std::chrono::milliseconds(5100));  // past the probe's cache
  auto r = call(*d.app, "GET", "/readyz");
  EXPECT_EQ(r.status, 503);
  EXPECT_NE(r.body.find("blob store not writable"), std::string::npos) << r.body;
}

TEST(Attack, ACorruptActiveVersionAtStartUpFallsBackToItsParent) {
  olivia::test::TempDir dir("olivia-attack-fallback");
  const auto data = dir / "data";
  olivia::test::write_lite_model(data / "models" / "v0001", 7);
  olivia::test::write_lite_model(data / "models" / "v0002", 9);
  {
    store::Database db(data / "olivia.db");
    db.write([](store::Writer& c) {
      store::insert_model(c, {"v0001", "models/v0001", std::nullopt, {}, false, ""});
      store::insert_model(c, {"v0002", "models/v0002", std::string("v0001"), {}, false, ""});
      store::set_active_model(c, "v0002");
    });
  }
  poison_tensors(data / "models" / "v0002" / "model.safetensors", "tsm.");
  ServerConfig c;
  c.data_dir = data.string();
  App app(c);
  app.start_model_load();
  app.wait_model_load();
  ASSERT_TRUE(app.models().current());
  EXPECT_EQ(app.models().current()->version, "v0001");
  EXPECT_EQ(call(app, "GET", "/readyz").status, 200);
  auto active = app.db().read([](store::Reader& conn) { return store::active_model(conn); });
  ASSERT_TRUE(active);
  EXPECT_EQ(active->version, "v0001");
  const auto audit = body_json(call(app, "GET", "/v1/audit"));
  EXPECT_NE(audit.dump().find("fallback_from"), std::string::npos);
}

// Step 1: Node 18's fetch ends a multipart body with the close delimiter and no CRLF
// (RFC 2046 allows it); cpp-httplib's own reader answered 400. Exactly those bytes, over
// a real socket, to the real HTTP layer.
TEST(Attack, AMultipartBodyWithoutTheFinalCrlfIsAccepted) {
  olivia::test::TempDir models("olivia-attack-mp");
  ServerConfig cfg;
  cfg.model_dir = olivia::test::write_lite_model(models / "v0001").string();
  olivia::test::ServerFixture f(cfg);
  const std::string boundary = "----formdata-undici-086849133964";
  const std::string png = olivia::test::synthetic_frame(11);
  for (const std::string tail : {"", "\r\n"}) {
    const std::string body = "--" + boundary + "\r\n" +
                             "Content-Disposition: form-data; name=\"image\"; filename=\"frame.png\"\r\n"
                             "Content-Type: image/png\r\n\r\n" +
                             png + "\r\n--" + boundary + "--" + tail;
    const std::string req = "POST /v1/images HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n"
                            "Content-Type: multipart/form-data; boundary=" + boundary + "\r\n" +
                            "Content-Length: " + std::to_string(body.size()) + "\r\n\r\n" + body;
    const std::string answer = olivia::test::raw_request(f.port(), req);
    EXPECT_TRUE(answer.rfind("HTTP/1.1 201", 0) == 0 || answer.rfind("HTTP/1.1 200", 0) == 0)
        << (tail.empty() ? "without" : "with") << " the final CRLF: " << answer.substr(0, 300);
  }
  // A body cut before its close delimiter is still refused, with the reason.
  const std::string cut = "--" + boundary + "\r\nContent-Disposition: form-data; name=\"image\"\r\n\r\n" + png;
  const std::string req = "POST /v1/images HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n"
                          "Content-Type: multipart/form-data; boundary=" + boundary + "\r\n" +
                          "Content-Length: " + std::to_string(cut.size()) + "\r\n\r\n" + cut;
  const std::string answer = olivia::test::raw_request(f.port(), req);
  EXPECT_EQ(answer.rfind("HTTP/1.1 400", 0), 0u) << answer.substr(0, 300);
  EXPECT_NE(answer.find("closing boundary"), std::string::npos) << answer.substr(0, 400);
}

}  // namespace
}  // namespace olivia::server
