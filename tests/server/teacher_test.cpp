// The teacher adapter against a local stand-in for an OpenAI-compatible
// chat-completions endpoint (an httplib server in this test).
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
  explicit StandInVlm(std::string content, int status = 200) : content_(std::move(content)), status_(status) {
    svr_.Post("/v1/chat/completions", [this](const httplib::Request& req, httplib::Response& res) {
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

TEST(Teacher, TeacherRunStoresPendingCaptionsWithProvenance) {
  StandInVlm vlm(R"({"long": "A person with a walker waits at the door; yield.", "short": "yield"})");
  olivia::test::TempDir models;
  ServerConfig cfg;
  cfg.model_dir = olivia::test::write_lite_model(models / "v0001").string();
  cfg.teacher_url = vlm.url();
  cfg.teacher_model = "stand-in-vlm";
  cfg.teacher_prompt = "Caption for a robot. JSON {\"long\", \"short\"}.";
  olivia::test::ServerFixture f(cfg);
  auto c = f.client();
  json up = {{"images", {olivia::test::b64(olivia::test::synthetic_frame(1)), olivia::test::b64(olivia::test::synthetic_frame(2))}}};
  ASSERT_EQ(c.Post("/v1/images", up.dump(), "application/json")->status, 201);
  auto run = c.Post("/v1/teacher:run", "{}", "application/json");
  ASSERT_EQ(run->status, 202) << run->body;
  EXPECT_EQ(json::parse(run->body)["queued"], 2);
  f.app().teacher_queue()->flush();
  auto caps = json::parse(c.Get("/v1/captions?status=pending")->body)["captions"];
  ASSERT_EQ(caps.size(), 2u);
  EXPECT_EQ(caps[0]["source"], "teacher:stand-in-vlm");
  EXPECT_EQ(caps[0]["short"], "yield");
  EXPECT_EQ(vlm.requests()[0]["messages"][0]["content"], cfg.teacher_prompt);
  // Already captioned images are not sent again.
  auto again = c.Post("/v1/teacher:run", "{}", "application/json");
  EXPECT_EQ(json::parse(again->body)["queued"], 0);
}

TEST(Teacher, TeacherRunWithoutATeacherIs409) {
  olivia::test::TempDir models;
  ServerConfig cfg;
  cfg.model_dir = olivia::test::write_lite_model(models / "v0001").string();
  olivia::test::ServerFixture f(cfg);
  auto r = f.client().Post("/v1/teacher:run", "{}", "application/json");
  EXPECT_EQ(r->status, 409);
}

}  // namespace
}  // namespace olivia::server
