// olivia::client::Api: the typed calls, every one against the real daemon
// (ServerFixture on port 0, in process) serving a random lite model. What the client
// sends is checked by the daemon accepting it and answering from it (the robot id and
// the store flag come back through the LLU buffer, the LiDAR point count through
// "lidar_points"); what it parses is checked against the daemon's own answers.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

// Eigen (through app.hpp) before httplib.h: httplib pulls in <resolv.h>, whose `_res`
// macro breaks Eigen's headers when they come second.
#include "olivia/server/app.hpp"
#include "../server/daemon_helpers.hpp"
#include "../server/server_fixture.hpp"
#include "olivia/client/api.hpp"

namespace {

using namespace olivia::client;
using nlohmann::json;
using olivia::test::synthetic_frame;

ClientConfig config_for(const std::string& url) {
  ClientConfig c;
  c.server = url;
  c.max_retries = 0;
  c.backoff = std::chrono::milliseconds(10);
  c.read_timeout = std::chrono::milliseconds(60000);  // a loaded machine plans slowly
  return c;
}

std::string url_of(const olivia::test::ServerFixture& srv) { return "http://127.0.0.1:" + std::to_string(srv.port()); }

const std::vector<std::string> kSeeds = {"a person walks on the left, keep right",
                                         "a group blocks the corridor, stop and wait",
                                         "an empty hallway, go straight"};

// The daemon with a complete random lite model "v0001" (three seed captions as D_T),
// its data dir inside the fixture's, and a client for it.
struct LiveDaemon {
  olivia::test::TempDir models{"olivia-client-model"};
  olivia::test::ServerFixture srv;
  Api api;

  explicit LiveDaemon(olivia::server::ServerConfig cfg = {})
      : srv(with_model(models, std::move(cfg))), api(config_for(url_of(srv))) {}

  static olivia::server::ServerConfig with_model(const olivia::test::TempDir& dir, olivia::server::ServerConfig cfg) {
    cfg.model_dir = olivia::test::write_lite_model(dir / "v0001", 7, kSeeds).string();
    cfg.llu_dedup_cosine = 1.0;  // random weights map different frames close together
    cfg.llu_sample = 1.0;
    return cfg;
  }
  std::filesystem::path data_dir() const { return srv.dir() / "data"; }
};

void expect_valid_plan(const PlanResult& r, const std::string& version) {
  EXPECT_EQ(r.model_version, version);
  ASSERT_EQ(r.trajectories.size(), 5u);
  for (const auto& t : r.trajectories) {
    ASSERT_EQ(t.poses.size(), 11u);
    for (const auto& p : t.poses) {
      for (double d : p) EXPECT_TRUE(std::isfinite(d));
    }
    EXPECT_TRUE(std::isfinite(t.score));
  }
  EXPECT_EQ(r.trajectories[0].poses[0], (std::array<double, 3>{0.0, 0.0, 0.0}));
  EXPECT_GE(r.selected, 0);
  EXPECT_LT(r.selected, 5);
  EXPECT_TRUE(std::isfinite(r.v));
  EXPECT_TRUE(std::isfinite(r.omega));
  EXPECT_TRUE(r.raw.at("control").at("v").is_number());  // parsed from the answer, not defaulted
  EXPECT_TRUE(r.raw.at("control").at("omega").is_number());
  for (const char* k : {"decode", "image_encoder", "retrieve", "tpn", "tsm", "total"}) {
    ASSERT_EQ(r.timing_ms.count(k), 1u) << k;
    EXPECT_GE(r.timing_ms.at(k), 0.0) << k;
  }
  EXPECT_GE(r.timing_ms.at("total"), r.timing_ms.at("tpn"));
  // D_T holds the three seeds: the context is one of them (a seed has no caption id).
  EXPECT_NE(std::find(kSeeds.begin(), kSeeds.end(), r.context.caption), kSeeds.end()) << r.context.caption;
  EXPECT_FALSE(r.context.caption_id.has_value());
  EXPECT_GE(r.context.similarity, -1.0001);
  EXPECT_LE(r.context.similarity, 1.0001);
}

std::string ascii_pcd(const std::vector<std::array<float, 3>>& pts) {
  std::ostringstream o;
  o << "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
    << "COUNT 1 1 1\nWIDTH " << pts.size() << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << pts.size()
    << "\nDATA ascii\n";
  for (const auto& p : pts) o << p[0] << " " << p[1] << " " << p[2] << "\n";
  return o.str();
}

int count_lines(const std::string& s) { return static_cast<int>(std::count(s.begin(), s.end(), '\n')); }

// ---- service and the error contract (no model) ------------------------------------

TEST(ApiDaemon, HealthOpenapiAndTypedNotFound) {
  olivia::test::ServerFixture srv({}, /*load_model=*/false);
  Api api(config_for("127.0.0.1:" + std::to_string(srv.port())));
  EXPECT_EQ(api.health()["status"], "ok");
  auto spec = api.openapi();
  EXPECT_EQ(spec["openapi"].get<std::string>().substr(0, 2), "3.");
  for (const char* p : {"/readyz", "/v1/plan", "/v1/images", "/v1/captions", "/v1/jobs", "/v1/models"}) {
    EXPECT_TRUE(spec["paths"].contains(p)) << p;
  }
  try {
    api.get_caption(123456);  // no such caption
    FAIL();
  } catch (const NotFoundError& e) {
    EXPECT_EQ(e.status(), 404);
    EXPECT_EQ(e.type(), "not_found");
    EXPECT_FALSE(std::string(e.what()).empty());
  }
}

TEST(ApiDaemon, ReadyWithoutAModelIsOverloaded503) {
  olivia::test::ServerFixture srv({}, /*load_model=*/false);
  Api api(config_for(url_of(srv)));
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
  const std::string robot = "olv_clientrobot0123456789abcd";
  {
    std::ofstream f(dir / "tokens");
    f << "operator tester " << token << "\n";
    f << "robot r1 " << robot << "\n";
  }
  olivia::server::ServerConfig cfg;
  cfg.tokens_file = (dir / "tokens").string();
  olivia::test::ServerFixture srv(cfg, /*load_model=*/false);
  const std::string url = url_of(srv);
  Api anon(config_for(url));
  EXPECT_EQ(anon.health()["status"], "ok");  // no role needed
  try {
    anon.list_models();
    FAIL() << "no token";
  } catch (const UnauthorizedError& e) {
    EXPECT_EQ(e.status(), 401);
    EXPECT_EQ(e.type(), "unauthorized");
  }
  auto with = config_for(url);
  with.token = "olv_wrongwrongwrongwrongwrong";
  EXPECT_THROW(Api(with).list_models(), UnauthorizedError);
  with.token = token;
  EXPECT_NO_THROW(Api(with).list_models());
  EXPECT_NO_THROW(Api(with).list_images());  // operator route
  with.token = robot;
  EXPECT_NO_THROW(Api(with).list_models());  // robots read models ...
  try {
    Api(with).list_images();  // ... but do not curate
    FAIL() << "robot on an operator route";
  } catch (const ForbiddenError& e) {
    EXPECT_EQ(e.status(), 403);
    EXPECT_EQ(e.type(), "forbidden");
  }
}

// ---- planning ---------------------------------------------------------------------

TEST(ApiClient, LidarFilesPickTheirWireFormat) {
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

TEST(ApiLive, PlanWithLidarAsPointsXyzFileAndPcdFile) {
  LiveDaemon d;
  EXPECT_EQ(d.api.ready()["status"], "ready") << d.api.ready().dump();

  // LiDAR as points, with a robot id and store: true (the frame enters the buffer).
  PlanRequest req;
  req.image = synthetic_frame(1);
  req.lidar = Lidar::from_points(olivia::test::ring_points(48));
  req.goal = {4.0, 0.5, 0.25};
  req.robot_id = "jackal-3";
  auto r = d.api.plan(req);
  expect_valid_plan(r, "v0001");
  EXPECT_EQ(r.raw["lidar_points"], 48);
  EXPECT_EQ(r.raw["buffer"], "queued");
  EXPECT_FALSE(r.image_id.has_value());  // not known before the buffer stored it
  d.srv.app().plans().buffer().flush();
  ListOptions buffered;
  buffered.filters["status"] = "buffered";
  auto imgs = d.api.list_images(buffered);
  ASSERT_EQ(imgs.items.size(), 1u);
  EXPECT_EQ(imgs.items[0].sha256, r.raw["image_sha256"].get<std::string>());
  EXPECT_EQ(imgs.items[0].origin, "plan");
  EXPECT_EQ(imgs.items[0].robot_id.value_or(""), "jackal-3");
  EXPECT_EQ(d.api.get_image_content(imgs.items[0].id), req.image);

  // The same frame again, store: false: the daemon now knows its id.
  req.store = false;
  auto again = d.api.plan(req);
  EXPECT_EQ(again.raw["buffer"], "off");
  ASSERT_TRUE(again.image_id.has_value());
  EXPECT_EQ(*again.image_id, imgs.items[0].id);

  olivia::test::TempDir dir("olivia-client-lidar");
  const auto ring = olivia::test::ring_points(64, 2.5f);
  olivia::test::write_file(dir / "scan.bin", olivia::test::xyz_bytes(ring));
  olivia::test::write_file(dir / "scan.pcd", ascii_pcd(olivia::test::ring_points(40, 4.0f)));

  // LiDAR as an xyz_f32 file.
  PlanRequest from_bin;
  from_bin.image = synthetic_frame(2);
  from_bin.lidar = Lidar::from_file((dir / "scan.bin").string());
  ASSERT_EQ(from_bin.lidar.format, "xyz_f32");
  from_bin.goal = {3.0, -1.0, 0.0};
  from_bin.store = false;
  auto rb = d.api.plan(from_bin);
  expect_valid_plan(rb, "v0001");
  EXPECT_EQ(rb.raw["lidar_points"], 64);
  EXPECT_EQ(rb.raw["buffer"], "off");

  // LiDAR as a PCD file.
  PlanRequest from_pcd = from_bin;
  from_pcd.image = synthetic_frame(3);
  from_pcd.lidar = Lidar::from_file((dir / "scan.pcd").string());
  ASSERT_EQ(from_pcd.lidar.format, "pcd");
  auto rp = d.api.plan(from_pcd);
  expect_valid_plan(rp, "v0001");
  EXPECT_EQ(rp.raw["lidar_points"], 40);

  // The daemon refuses what the client would send wrong.
  PlanRequest bad = from_bin;
  bad.lidar = Lidar::from_bytes("xyz_f32", "12345");
  try {
    d.api.plan(bad);
    FAIL() << "5 bytes of xyz_f32";
  } catch (const InvalidRequestError& e) {
    EXPECT_EQ(e.status(), 400);
    EXPECT_NE(std::string(e.what()).find("lidar"), std::string::npos) << e.what();
  }
  bad = from_bin;
  bad.image = "not an image";
  EXPECT_THROW(d.api.plan(bad), UnsupportedMediaTypeError);  // neither PNG nor JPEG
  // Only the first frame was buffered.
  d.srv.app().plans().buffer().flush();
  EXPECT_EQ(d.api.list_images().items.size(), 1u);
}

TEST(ApiLive, RetrieveAndEmbed) {
  LiveDaemon d;
  auto r = d.api.retrieve(synthetic_frame(5), 2);
  EXPECT_EQ(r.model_version, "v0001");
  EXPECT_EQ(r.raw["bank_size"], 3);
  ASSERT_EQ(r.results.size(), 2u);
  for (const auto& c : r.results) {
    EXPECT_NE(std::find(kSeeds.begin(), kSeeds.end(), c.caption), kSeeds.end()) << c.caption;
    EXPECT_FALSE(c.caption_id.has_value());
    EXPECT_TRUE(std::isfinite(c.similarity));
  }
  EXPECT_GE(r.results[0].similarity, r.results[1].similarity);  // best first
  EXPECT_NE(r.results[0].caption, r.results[1].caption);
  EXPECT_EQ(d.api.retrieve(synthetic_frame(5), 0).results.size(), 3u);  // the default k (5), capped by D_T
  EXPECT_THROW(d.api.retrieve(synthetic_frame(5), 100000), InvalidRequestError);

  auto e = d.api.embed_texts({"keep right", "stop and wait"});
  EXPECT_EQ(e.model_version, "v0001");
  ASSERT_EQ(e.embeddings.size(), 2u);
  for (const auto& v : e.embeddings) {
    ASSERT_FALSE(v.empty());
    double n = 0;
    for (float x : v) n += static_cast<double>(x) * x;
    EXPECT_NEAR(n, 1.0, 1e-3);
  }
  auto ei = d.api.embed_images({synthetic_frame(6)});
  ASSERT_EQ(ei.embeddings.size(), 1u);
  EXPECT_EQ(ei.embeddings[0].size(), e.embeddings[0].size());
}

// ---- curation ---------------------------------------------------------------------

TEST(ApiLive, ImagesUploadDedupListAndNotFound) {
  LiveDaemon d;
  const std::string a = synthetic_frame(11), b = synthetic_frame(12);
  auto up = d.api.upload_images({{a, "a.png", "jackal-9"}, {b, "b.png", "jackal-9"}});
  ASSERT_EQ(up.size(), 2u);
  for (const auto& im : up) {
    EXPECT_GT(im.id, 0);
    EXPECT_TRUE(im.created);
    EXPECT_EQ(im.mime, "image/png");
    EXPECT_EQ(im.robot_id.value_or(""), "jackal-9");
    EXPECT_EQ(im.origin, "upload");
    EXPECT_EQ(im.status, "buffered");
    EXPECT_EQ(im.width, 96);
    EXPECT_EQ(im.height, 72);
    EXPECT_EQ(im.sha256.size(), 64u);
  }
  EXPECT_NE(up[0].id, up[1].id);
  EXPECT_EQ(up[0].bytes, static_cast<std::int64_t>(a.size()));

  // Dedup by sha256: the same bytes again are the same image.
  auto again = d.api.upload_images({{a, "again.png", ""}});
  ASSERT_EQ(again.size(), 1u);
  EXPECT_EQ(again[0].id, up[0].id);
  EXPECT_EQ(again[0].sha256, up[0].sha256);
  EXPECT_FALSE(again[0].created);

  auto got = d.api.get_image(up[1].id);
  EXPECT_EQ(got.id, up[1].id);
  EXPECT_EQ(got.sha256, up[1].sha256);
  EXPECT_TRUE(got.raw["captions"].is_array());
  EXPECT_EQ(d.api.get_image_content(up[1].id), b);

  auto all = d.api.list_images();
  ASSERT_EQ(all.items.size(), 2u);
  EXPECT_EQ(all.next_cursor, "");
  ListOptions one;
  one.limit = 1;
  auto first = d.api.list_images(one);
  ASSERT_EQ(first.items.size(), 1u);
  EXPECT_EQ(first.items[0].id, up[0].id);
  one.cursor = first.next_cursor;
  ASSERT_FALSE(one.cursor.empty());
  auto second = d.api.list_images(one);
  ASSERT_EQ(second.items.size(), 1u);
  EXPECT_EQ(second.items[0].id, up[1].id);
  EXPECT_EQ(second.next_cursor, "") << "a full last page says nothing follows";
  ListOptions two;
  two.limit = 2;
  EXPECT_EQ(d.api.list_images(two).next_cursor, "") << "exactly `limit` rows in all";
  ListOptions captioned;
  captioned.filters["status"] = "captioned";
  EXPECT_TRUE(d.api.list_images(captioned).items.empty());
  ListOptions robot;
  robot.filters["robot_id"] = "jackal-404";
  EXPECT_TRUE(d.api.list_images(robot).items.empty());

  try {
    d.api.get_image(999999);
    FAIL() << "no such image";
  } catch (const NotFoundError& e) {
    EXPECT_EQ(e.status(), 404);
    EXPECT_EQ(e.type(), "not_found");
  }
  EXPECT_THROW(d.api.get_image_content(999999), NotFoundError);
  EXPECT_THROW(d.api.upload_images({{"not an image", "x.png", ""}}), UnsupportedMediaTypeError);

  d.api.delete_image(up[1].id);
  EXPECT_THROW(d.api.get_image(up[1].id), NotFoundError);
  EXPECT_EQ(d.api.list_images().items.size(), 1u);
}

TEST(ApiLive, CaptionsCreateImportListPageReviewEditExport) {
  LiveDaemon d;
  auto up = d.api.upload_images({{synthetic_frame(21), "a.png", ""}, {synthetic_frame(22), "b.png", ""}});
  ASSERT_EQ(up.size(), 2u);
  const auto img1 = up[0].id, img2 = up[1].id;

  // Through the API: an operator's caption is accepted as given, a teacher's waits.
  auto c1 = d.api.add_caption(img1, "a man walks toward the robot on the left", "keep right", "");
  EXPECT_GT(c1.id, 0);
  EXPECT_EQ(c1.image_id, img1);
  EXPECT_EQ(c1.status, "accepted");
  EXPECT_EQ(c1.source, "operator:local");
  EXPECT_EQ(c1.revision, 1);
  auto c2 = d.api.add_caption(img2, "two nurses talk in the middle of the hall", "pass on the right", "teacher:test");
  EXPECT_EQ(c2.status, "pending");
  EXPECT_EQ(c2.source, "teacher:test");
  EXPECT_THROW(d.api.add_caption(999999, "l", "s", ""), NotFoundError);
  EXPECT_THROW(d.api.add_caption(img1, "", "s", ""), InvalidRequestError);

  // Import: per-line results, bad lines reported, not fatal; a repeated line is not a new caption.
  const std::string line1 = json{{"image_id", img1}, {"long", "a wet floor sign stands on the right"},
                                 {"short", "keep left"}, {"source", "teacher:gpt-4o"}}.dump();
  const std::string line3 = json{{"image_sha256", up[1].sha256}, {"long", "a child runs across the corridor"},
                                 {"short", "stop and wait"}, {"source", "teacher:gpt-4o"}}.dump();
  const std::string line4 = json{{"image_id", 999999}, {"long", "l"}, {"short", "s"}}.dump();
  auto imp = d.api.import_captions(line1 + "\nnot json\n" + line3 + "\n" + line4 + "\n" + line1 + "\n");
  ASSERT_EQ(imp.lines.size(), 5u);
  EXPECT_EQ(imp.ok, 3);
  EXPECT_EQ(imp.failed, 2);
  EXPECT_EQ(imp.raw["created"], 2);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(imp.lines[static_cast<std::size_t>(i)].line, i + 1);
  ASSERT_TRUE(imp.lines[0].caption_id.has_value());
  EXPECT_EQ(imp.lines[0].status, "pending");
  EXPECT_TRUE(imp.lines[0].error.empty());
  EXPECT_FALSE(imp.lines[1].caption_id.has_value());
  EXPECT_NE(imp.lines[1].error.find("line 2"), std::string::npos) << imp.lines[1].error;
  EXPECT_NE(imp.lines[1].error.find("not a JSON object"), std::string::npos) << imp.lines[1].error;
  ASSERT_TRUE(imp.lines[2].caption_id.has_value());
  EXPECT_NE(imp.lines[3].error.find("does not exist"), std::string::npos) << imp.lines[3].error;
  EXPECT_EQ(imp.lines[3].raw["error"]["type"], "not_found");
  EXPECT_EQ(imp.lines[4].caption_id, imp.lines[0].caption_id);
  EXPECT_EQ(imp.lines[4].raw["created"], false);
  const auto c3 = *imp.lines[0].caption_id, c4 = *imp.lines[2].caption_id;
  EXPECT_THROW(d.api.import_captions(""), InvalidRequestError);

  // List with a status filter, paged one at a time through the cursor.
  ListOptions pending;
  pending.filters["status"] = "pending";
  pending.limit = 1;
  std::vector<std::int64_t> ids;
  auto page = d.api.list_captions(pending);
  ASSERT_EQ(page.items.size(), 1u);
  ASSERT_EQ(page.next_cursor, std::to_string(page.items[0].id));
  for (int guard = 0; guard < 10; ++guard) {
    for (const auto& c : page.items) {
      EXPECT_EQ(c.status, "pending");
      ids.push_back(c.id);
    }
    if (page.next_cursor.empty()) break;
    pending.cursor = page.next_cursor;
    page = d.api.list_captions(pending);
    EXPECT_LE(page.items.size(), 1u);
  }
  EXPECT_EQ(ids, (std::vector<std::int64_t>{c2.id, c3, c4}));
  ListOptions accepted;
  accepted.filters["status"] = "accepted";
  auto acc = d.api.list_captions(accepted);
  ASSERT_EQ(acc.items.size(), 1u);
  EXPECT_EQ(acc.items[0].id, c1.id);
  EXPECT_EQ(d.api.list_captions().items.size(), 4u);
  ListOptions wrong;
  wrong.filters["status"] = "maybe";
  EXPECT_THROW(d.api.list_captions(wrong), InvalidRequestError);

  // Get: the caption with its revisions.
  auto g = d.api.get_caption(c3);
  EXPECT_EQ(g.id, c3);
  EXPECT_EQ(g.image_id, img1);
  EXPECT_EQ(g.source, "teacher:gpt-4o");
  EXPECT_EQ(g.long_text, "a wet floor sign stands on the right");
  EXPECT_EQ(g.short_text, "keep left");
  ASSERT_EQ(g.revisions.size(), 1u);
  EXPECT_EQ(g.revisions[0].revision, 1);
  EXPECT_EQ(g.revisions[0].status, "pending");

  // Accept: a new revision, the reviewer recorded, D_T grows by the accepted caption.
  const auto bank_before = d.api.bank()["size"].get<int>();
  auto a = d.api.accept_caption(c3);
  EXPECT_EQ(a.status, "accepted");
  EXPECT_EQ(a.revision, 2);
  EXPECT_EQ(a.reviewer.value_or(""), "local");
  ASSERT_EQ(a.revisions.size(), 2u);
  EXPECT_EQ(a.revisions[1].status, "accepted");
  EXPECT_EQ(d.api.bank()["size"].get<int>(), bank_before + 1);

  // Patch: edit long and short (status unchanged), then reject another.
  CaptionPatch edit;
  edit.long_text = "a child runs across the corridor from the left";
  edit.short_text = "slow down";
  auto e = d.api.patch_caption(c4, edit);
  EXPECT_EQ(e.long_text, *edit.long_text);
  EXPECT_EQ(e.short_text, "slow down");
  EXPECT_EQ(e.status, "pending");
  EXPECT_EQ(e.revision, 2);
  auto eg = d.api.get_caption(c4);
  ASSERT_EQ(eg.revisions.size(), 2u);
  EXPECT_EQ(eg.revisions[0].long_text, "a child runs across the corridor");
  EXPECT_EQ(eg.revisions[1].long_text, *edit.long_text);
  EXPECT_EQ(d.api.reject_caption(c2.id).status, "rejected");
  EXPECT_THROW(d.api.patch_caption(c4, CaptionPatch{}), InvalidRequestError);  // nothing to change
  EXPECT_THROW(d.api.accept_caption(999999), NotFoundError);

  // Image status follows its captions.
  ListOptions captioned;
  captioned.filters["status"] = "captioned";
  auto cap_imgs = d.api.list_images(captioned);
  ASSERT_EQ(cap_imgs.items.size(), 1u);
  EXPECT_EQ(cap_imgs.items[0].id, img1);
  EXPECT_EQ(d.api.get_image(img1).raw["captions"].size(), 2u);

  // Export: JSONL, one line per caption, with the image's sha256.
  const auto jsonl = d.api.export_captions();
  EXPECT_EQ(count_lines(jsonl), 4);
  std::istringstream in(jsonl);
  std::set<std::int64_t> exported;
  for (std::string l; std::getline(in, l);) {
    auto j = json::parse(l);
    exported.insert(j["id"].get<std::int64_t>());
    EXPECT_EQ(j["image_sha256"], j["image_id"] == img1 ? up[0].sha256 : up[1].sha256);
  }
  EXPECT_EQ(exported, (std::set<std::int64_t>{c1.id, c2.id, c3, c4}));
  EXPECT_EQ(count_lines(d.api.export_captions(accepted)), 2);
}

// ---- jobs -------------------------------------------------------------------------

TEST(ApiLive, JobsCreateWatchListAndRefuse) {
  LiveDaemon d;
  auto job = d.api.create_job("rebuild_bank");
  EXPECT_GT(job.id, 0);
  EXPECT_EQ(job.kind, "rebuild_bank");
  EXPECT_TRUE(job.state == "queued" || job.state == "running") << job.state;

  std::vector<std::string> events;
  int progress_with_job = 0;
  auto final_job = d.api.watch_job(job.id, [&](const JobEvent& e) {
    events.push_back(e.event);
    if (e.event == "progress" && e.job) {
      ++progress_with_job;
      EXPECT_EQ(e.job->id, job.id);
      EXPECT_GE(e.job->progress, 0.0);
      EXPECT_LE(e.job->progress, 1.0);
    }
    return true;
  });
  EXPECT_GE(progress_with_job, 1);
  ASSERT_FALSE(events.empty());
  EXPECT_EQ(events.back(), "end");
  EXPECT_EQ(final_job.id, job.id);
  EXPECT_EQ(final_job.state, "succeeded") << final_job.raw.dump();
  EXPECT_TRUE(final_job.finished());
  EXPECT_DOUBLE_EQ(final_job.progress, 1.0);
  EXPECT_EQ(final_job.metrics["bank_size"], 3);
  EXPECT_EQ(d.api.get_job(job.id).state, "succeeded");

  try {
    d.api.create_job("nonsense");
    FAIL() << "an unknown job kind";
  } catch (const InvalidRequestError& e) {
    EXPECT_EQ(e.status(), 400);
    EXPECT_EQ(e.type(), "invalid_request");
  }
  EXPECT_THROW(d.api.create_job("train", {{"epochs", 0}}), InvalidRequestError);
  EXPECT_THROW(d.api.get_job(999999), NotFoundError);
  EXPECT_THROW(d.api.watch_job(999999, [](const JobEvent&) { return true; }), NotFoundError);
  EXPECT_THROW(d.api.cancel_job(job.id), ConflictError);  // already succeeded

  auto jobs = d.api.list_jobs();
  ASSERT_EQ(jobs.items.size(), 1u);
  EXPECT_EQ(jobs.items[0].id, job.id);
  EXPECT_EQ(jobs.items[0].kind, "rebuild_bank");
  EXPECT_EQ(jobs.items[0].state, "succeeded");
  ListOptions trains;
  trains.filters["kind"] = "train";
  EXPECT_TRUE(d.api.list_jobs(trains).items.empty());
  ListOptions done;
  done.filters["state"] = "succeeded";
  EXPECT_EQ(d.api.list_jobs(done).items.size(), 1u);
}

// ---- models -----------------------------------------------------------------------

TEST(ApiLive, ModelsListActivateRollbackAndNotFound) {
  LiveDaemon d;
  auto models = d.api.list_models();
  ASSERT_EQ(models.size(), 1u);
  EXPECT_EQ(models[0].version, "v0001");
  EXPECT_TRUE(models[0].active);
  EXPECT_FALSE(models[0].parent.has_value());
  EXPECT_EQ(models[0].raw["serving"], true);

  // A second version registered by hand (as `olivia train` output would be).
  olivia::test::write_lite_model(d.data_dir() / "models" / "v0002", 99);
  d.srv.app().db().write([](olivia::store::Writer& c) {
    olivia::store::insert_model(c, {"v0002", "models/v0002", std::string("v0001"), {{"note", "hand"}}, false, ""});
  });
  models = d.api.list_models();
  ASSERT_EQ(models.size(), 2u);
  EXPECT_EQ(models[1].version, "v0002");
  EXPECT_FALSE(models[1].active);
  EXPECT_EQ(models[1].parent.value_or(""), "v0001");
  auto v2 = d.api.get_model("v0002");
  EXPECT_EQ(v2.card["note"], "hand");
  EXPECT_FALSE(v2.active);

  auto m = d.api.activate_model("v0002");
  EXPECT_EQ(m.version, "v0002");
  EXPECT_TRUE(m.active);
  EXPECT_EQ(m.raw["previous"], "v0001");
  models = d.api.list_models();
  ASSERT_EQ(models.size(), 2u);
  EXPECT_FALSE(models[0].active);
  EXPECT_TRUE(models[1].active);
  PlanRequest req;
  req.image = synthetic_frame(31);
  req.lidar = Lidar::from_points(olivia::test::ring_points(16));
  req.goal = {2.0, 0.0, 0.0};
  req.store = false;
  EXPECT_EQ(d.api.plan(req).model_version, "v0002");

  // Rollback.
  auto back = d.api.activate_model("v0001");
  EXPECT_EQ(back.version, "v0001");
  EXPECT_EQ(back.raw["previous"], "v0002");
  models = d.api.list_models();
  ASSERT_EQ(models.size(), 2u);
  EXPECT_TRUE(models[0].active);
  EXPECT_FALSE(models[1].active);
  EXPECT_EQ(d.api.plan(req).model_version, "v0001");

  try {
    d.api.activate_model("v9999");
    FAIL() << "no such version";
  } catch (const NotFoundError& e) {
    EXPECT_EQ(e.status(), 404);
    EXPECT_EQ(e.type(), "not_found");
  }
  EXPECT_THROW(d.api.get_model("v9999"), NotFoundError);
  EXPECT_TRUE(d.api.list_models()[0].active);  // a failed activation changed nothing
}

}  // namespace
