// The teacher adapter against a local stand-in for an OpenAI-compatible
// chat-completions endpoint (an httplib server in this test), and the teacher_run job
// over the real server: listed with the other jobs, progress per image, one at a time,
// cancellable, resumed after a restart without captioning an image twice.
#include "olivia/server/teacher.hpp"

#include <gtest/gtest.h>

#include "daemon_helpers.hpp"
#include "server_fixture.hpp"

namespace olivia::server {
namespace {

using nlohmann::json;

// Speaks the chat-completions protocol: checks the request, answers a fixed caption.
class StandInVlm {
 public:
  // `delay`: how long each answer takes (a slow teacher, for jobs caught mid-run).
  explicit StandInVlm(std::string content, int status = 200, std::chrono::milliseconds delay = {})
      : content_(std::move(content)), status_(status), delay_(delay) {
    svr_.Post("/v1/chat/completions", [this](const httplib::Request& req, httplib::Response& res) {
      std::this_thread::sleep_for(delay_);
      {
        std::lock_guard lock(mu_);
        requests_.push_back(json::parse(req.body, nullptr, false));
        auth_.push_back(req.get_header_value("Authorization"));
      }
      json answer = {{"id", "chatcmpl-1"},
                     {"object", "chat.completion"},
                     {"choices", {{{"index", 0}, {"finish_reason", "stop"},
                                   {"message", {{"role", "assistant"}, {"content", content_}}}}}}};
      res.status = status_;
      res.set_content(answer.dump(), "application/json");
    });
    port_ = svr_.bind_to_any_port("127.0.0.1");
    thread_ = std::thread([this] { svr_.listen_after_bind(); });
    while (!svr_.is_running()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ~StandInVlm() {
    svr_.stop();
    thread_.join();
  }
  std::string url() const { return "http://127.0.0.1:" + std::to_string(port_) + "/v1/chat/completions"; }
  std::vector<json> requests() {
    std::lock_guard lock(mu_);
    return requests_;
  }
  std::vector<std::string> auth() {
    std::lock_guard lock(mu_);
    return auth_;
  }

 private:
  httplib::Server svr_;
  std::string content_;
  int status_;
  std::chrono::milliseconds delay_;
  int port_ = 0;
  std::thread thread_;
  std::mutex mu_;
  std::vector<json> requests_;
  std::vector<std::string> auth_;
};

TEST(Teacher, SendsTheImageAsADataUrlAndParsesTheCaptions) {
  StandInVlm vlm("```json\n{\"long\": \"Two people approach in a narrow hallway; keep right.\", \"short\": \"keep right\"}\n```");
  TeacherConfig c;
  c.url = vlm.url();
  c.model = "stand-in-vlm";
  c.api_key = "sk-test";
  Teacher t(c);
  const auto png = olivia::test::synthetic_frame(1);
  auto cap = t.caption(png, "image/png");
  EXPECT_EQ(cap.short_text, "keep right");
  EXPECT_NE(cap.long_text.find("narrow hallway"), std::string::npos);
  auto reqs = vlm.requests();
  ASSERT_EQ(reqs.size(), 1u);
  EXPECT_EQ(reqs[0]["model"], "stand-in-vlm");
  const auto& user = reqs[0]["messages"][1]["content"];
  const std::string url = user[1]["image_url"]["url"];
  EXPECT_EQ(url.rfind("data:image/png;base64,", 0), 0u);
  EXPECT_EQ(url.substr(22), olivia::test::b64(png));
  EXPECT_NE(reqs[0]["messages"][0]["content"].get<std::string>().find("\"short\""), std::string::npos);
  EXPECT_EQ(vlm.auth()[0], "Bearer sk-test");
}

TEST(Teacher, BadAnswersAndDeadEndpointsAreErrorsNotCrashes) {
  StandInVlm noise("I cannot caption this.");
  TeacherConfig c;
  c.url = noise.url();
  EXPECT_THROW(Teacher(c).caption("x", "image/png"), Error);
  StandInVlm down("{}", 500);
  c.url = down.url();
  EXPECT_THROW(Teacher(c).caption("x", "image/png"), Error);
  c.url = "http://127.0.0.1:1/v1/chat/completions";
  c.timeout_s = 2;
  EXPECT_THROW(Teacher(c).caption("x", "image/png"), Error);
  EXPECT_THROW(Teacher::parse_answer(R"({"choices": [{"message": {"content": "{\"long\": \"\"}"}}]})"), Error);
}

json wait_job(httplib::Client& c, std::int64_t id, const std::function<bool(const json&)>& done, int seconds = 60) {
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

bool finished(const json& j) { return j["state"] != "queued" && j["state"] != "running"; }

ServerConfig teacher_config(const olivia::test::TempDir& models, const StandInVlm& vlm) {
  ServerConfig cfg;
  cfg.model_dir = olivia::test::write_lite_model(models / "v0001").string();
  cfg.teacher_url = vlm.url();
  cfg.teacher_model = "stand-in-vlm";
  cfg.llu_batch = 1000;  // no automatic llu_update
  return cfg;
}

void upload_frames(httplib::Client& c, int n) {
  json imgs = json::array();
  for (int i = 1; i <= n; ++i) imgs.push_back(olivia::test::b64(olivia::test::synthetic_frame(static_cast<std::uint64_t>(i))));
  auto r = c.Post("/v1/images", json{{"images", imgs}}.dump(), "application/json");
  ASSERT_EQ(r->status, 201) << r->body;
}

TEST(Teacher, TeacherRunIsAJobThatStoresPendingCaptionsWithProvenance) {
  StandInVlm vlm(R"({"long": "A person with a walker waits at the door; yield.", "short": "yield"})");
  olivia::test::TempDir models;
  auto cfg = teacher_config(models, vlm);
  cfg.teacher_prompt = "Caption for a robot. JSON {\"long\", \"short\"}.";
  olivia::test::ServerFixture f(cfg);
  auto c = f.client();
  upload_frames(c, 2);
  auto run = c.Post("/v1/teacher:run", "{}", "application/json");
  ASSERT_EQ(run->status, 202) << run->body;
  const auto job = json::parse(run->body);
  EXPECT_EQ(job["kind"], "teacher_run");
  EXPECT_TRUE(job["state"] == "queued" || job["state"] == "running") << job.dump();
  EXPECT_EQ(job["params"]["image_ids"].size(), 2u);
  const auto id = job["id"].get<std::int64_t>();
  // Listed with the other jobs.
  auto listed = json::parse(c.Get("/v1/jobs?kind=teacher_run")->body)["jobs"];
  ASSERT_EQ(listed.size(), 1u);
  EXPECT_EQ(listed[0]["id"], id);
  auto done = wait_job(c, id, finished);
  EXPECT_EQ(done["state"], "succeeded") << done.dump();
  EXPECT_EQ(done["progress"]["step"], 2);  // images done
  EXPECT_DOUBLE_EQ(done["progress"]["fraction"].get<double>(), 1.0);
  EXPECT_EQ(done["metrics"]["images"], 2);
  EXPECT_EQ(done["metrics"]["captioned"], 2);
  EXPECT_EQ(done["metrics"]["failed"], 0);
  EXPECT_EQ(done["metrics"]["source"], "teacher:stand-in-vlm");
  auto caps = json::parse(c.Get("/v1/captions?status=pending")->body)["captions"];
  ASSERT_EQ(caps.size(), 2u);
  EXPECT_EQ(caps[0]["source"], "teacher:stand-in-vlm");
  EXPECT_EQ(caps[0]["short"], "yield");
  EXPECT_EQ(vlm.requests()[0]["messages"][0]["content"], cfg.teacher_prompt);
  // Already captioned images are not chosen again.
  auto again = c.Post("/v1/teacher:run", "{}", "application/json");
  ASSERT_EQ(again->status, 202) << again->body;
  EXPECT_TRUE(json::parse(again->body)["params"]["image_ids"].empty()) << again->body;
  // Nor sent again when named: skipped.
  auto again_done = wait_job(c, json::parse(again->body)["id"].get<std::int64_t>(), finished);
  EXPECT_EQ(again_done["state"], "succeeded");
  auto named = c.Post("/v1/jobs", json{{"kind", "teacher_run"}, {"params", {{"image_ids", done["params"]["image_ids"]}}}}.dump(),
                      "application/json");
  ASSERT_EQ(named->status, 201) << named->body;  // through POST /v1/jobs as well
  auto named_done = wait_job(c, json::parse(named->body)["id"].get<std::int64_t>(), finished);
  EXPECT_EQ(named_done["state"], "succeeded") << named_done.dump();
  EXPECT_EQ(named_done["metrics"]["skipped"], 2);
  EXPECT_EQ(vlm.requests().size(), 2u);
  // Bad input is refused before anything is queued.
  EXPECT_EQ(c.Post("/v1/teacher:run", R"({"image_ids": "x"})", "application/json")->status, 400);
  EXPECT_EQ(c.Post("/v1/teacher:run", R"({"image_ids": [999999]})", "application/json")->status, 404);
  EXPECT_EQ(c.Post("/v1/jobs", R"({"kind": "teacher_run", "params": {"limit": 0}})", "application/json")->status, 400);
}

TEST(Teacher, ATeacherRunIsOneAtATimeAndCancellable) {
  StandInVlm vlm(R"({"long": "An empty corridor; go ahead.", "short": "go"})", 200, std::chrono::milliseconds(150));
  olivia::test::TempDir models;
  olivia::test::ServerFixture f(teacher_config(models, vlm));
  auto c = f.client();
  upload_frames(c, 6);
  auto run = c.Post("/v1/teacher:run", "{}", "application/json");
  ASSERT_EQ(run->status, 202) << run->body;
  const auto id = json::parse(run->body)["id"].get<std::int64_t>();
  // A duplicate is refused, as POST /v1/jobs refuses one.
  EXPECT_EQ(c.Post("/v1/teacher:run", "{}", "application/json")->status, 409);
  EXPECT_EQ(c.Post("/v1/jobs", R"({"kind": "teacher_run"})", "application/json")->status, 409);
  wait_job(c, id, [](const json& j) { return j["progress"]["step"].get<int>() >= 1; });
  auto cancel = c.Post(("/v1/jobs/" + std::to_string(id) + "/cancel").c_str(), "", "application/json");
  EXPECT_EQ(cancel->status, 202) << cancel->body;
  auto done = wait_job(c, id, finished);
  EXPECT_EQ(done["state"], "cancelled") << done.dump();
  EXPECT_LT(done["progress"]["step"].get<int>(), 6);
  EXPECT_LT(vlm.requests().size(), 6u);
}

TEST(Teacher, ATeacherRunInterruptedByARestartResumesWithoutCaptioningTwice) {
  StandInVlm vlm(R"({"long": "Two people stand by the lift; pass on the right.", "short": "pass right"})", 200,
                 std::chrono::milliseconds(250));
  olivia::test::TempDir models, data;
  auto cfg = teacher_config(models, vlm);
  cfg.data_dir = (data / "var").string();
  std::int64_t id = 0;
  {
    olivia::test::ServerFixture f(cfg);
    auto c = f.client();
    upload_frames(c, 3);
    auto run = c.Post("/v1/teacher:run", "{}", "application/json");
    ASSERT_EQ(run->status, 202) << run->body;
    id = json::parse(run->body)["id"].get<std::int64_t>();
    wait_job(c, id, [](const json& j) { return j["progress"]["step"].get<int>() >= 1; });
  }  // the daemon stops mid-job: the job is left running, its lease held
  olivia::test::ServerFixture f(cfg);
  auto c = f.client();
  auto done = wait_job(c, id, finished);
  EXPECT_EQ(done["state"], "succeeded") << done.dump();
  EXPECT_EQ(done["attempts"], 2);
  EXPECT_EQ(done["progress"]["step"], 3);
  EXPECT_GE(done["metrics"]["skipped"].get<int>(), 1);  // captioned before the restart
  EXPECT_EQ(done["metrics"]["skipped"].get<int>() + done["metrics"]["captioned"].get<int>(), 3);
  // Every image captioned exactly once, each sent to the teacher once.
  EXPECT_EQ(json::parse(c.Get("/v1/captions?status=pending")->body)["captions"].size(), 3u);
  EXPECT_EQ(vlm.requests().size(), 3u);
}

TEST(Teacher, ATeacherThatFailsEveryImageFailsTheJob) {
  StandInVlm down("{}", 500);
  olivia::test::TempDir models;
  olivia::test::ServerFixture f(teacher_config(models, down));
  auto c = f.client();
  upload_frames(c, 2);
  auto run = c.Post("/v1/teacher:run", "{}", "application/json");
  ASSERT_EQ(run->status, 202) << run->body;
  auto done = wait_job(c, json::parse(run->body)["id"].get<std::int64_t>(), finished);
  EXPECT_EQ(done["state"], "failed") << done.dump();
  EXPECT_NE(done["error"].get<std::string>().find("HTTP 500"), std::string::npos) << done.dump();
  EXPECT_TRUE(json::parse(c.Get("/v1/captions")->body)["captions"].empty());
}

TEST(Teacher, TeacherRunWithoutATeacherIs409) {
  olivia::test::TempDir models;
  ServerConfig cfg;
  cfg.model_dir = olivia::test::write_lite_model(models / "v0001").string();
  olivia::test::ServerFixture f(cfg);
  auto r = f.client().Post("/v1/teacher:run", "{}", "application/json");
  EXPECT_EQ(r->status, 409);
  EXPECT_EQ(f.client().Post("/v1/jobs", R"({"kind": "teacher_run"})", "application/json")->status, 409);
  EXPECT_TRUE(json::parse(f.client().Get("/v1/jobs")->body)["jobs"].empty());
}

}  // namespace
}  // namespace olivia::server
