// The role matrix, table-driven over the router's routes: each role reaches exactly
// the routes of its level (API.md: robot < operator < admin), over the real server.
#include <gtest/gtest.h>

#include <map>
#include <set>

#include "daemon_helpers.hpp"
#include "server_fixture.hpp"

namespace olivia::server {
namespace {

// API.md's table: the least role of every route. A route added without a row here fails.
const std::map<std::pair<std::string, std::string>, Role> kExpected = {
    {{"GET", "/healthz"}, Role::kNone},
    {{"GET", "/readyz"}, Role::kNone},
    {{"GET", "/metrics"}, Role::kNone},
    {{"GET", "/v1/openapi.json"}, Role::kNone},
    {{"POST", "/v1/plan"}, Role::kRobot},
    {{"POST", "/v1/retrieve"}, Role::kRobot},
    {{"POST", "/v1/embed/image"}, Role::kRobot},
    {{"POST", "/v1/embed/text"}, Role::kRobot},
    {{"GET", "/v1/models"}, Role::kRobot},
    {{"GET", "/v1/models/{version}"}, Role::kRobot},
    {{"GET", "/v1/images"}, Role::kOperator},
    {{"POST", "/v1/images"}, Role::kOperator},
    {{"GET", "/v1/images/{id}"}, Role::kOperator},
    {{"GET", "/v1/images/{id}/content"}, Role::kOperator},
    {{"DELETE", "/v1/images/{id}"}, Role::kOperator},
    {{"POST", "/v1/images/{id}/captions"}, Role::kOperator},
    {{"POST", "/v1/captions:import"}, Role::kOperator},
    {{"GET", "/v1/captions"}, Role::kOperator},
    {{"GET", "/v1/captions:export"}, Role::kOperator},
    {{"GET", "/v1/captions/{id}"}, Role::kOperator},
    {{"PATCH", "/v1/captions/{id}"}, Role::kOperator},
    {{"POST", "/v1/teacher:run"}, Role::kOperator},
    {{"GET", "/v1/bank"}, Role::kOperator},
    {{"POST", "/v1/bank:rebuild"}, Role::kOperator},
    {{"POST", "/v1/jobs"}, Role::kOperator},
    {{"GET", "/v1/jobs"}, Role::kOperator},
    {{"GET", "/v1/jobs/{id}"}, Role::kOperator},
    {{"GET", "/v1/jobs/{id}/events"}, Role::kOperator},
    {{"POST", "/v1/jobs/{id}/cancel"}, Role::kOperator},
    {{"POST", "/v1/models/{version}/activate"}, Role::kOperator},
    {{"GET", "/v1/audit"}, Role::kOperator},
    {{"GET", "/v1/whoami"}, Role::kRobot},
    {{"GET", "/v1/tokens"}, Role::kAdmin},
    {{"POST", "/v1/tokens"}, Role::kAdmin},
    {{"DELETE", "/v1/tokens/{name}"}, Role::kAdmin},
};

std::string concrete(std::string pattern) {
  for (auto [from, to] : {std::pair<std::string, std::string>{"{id}", "999999"}, {"{version}", "v9999"}, {"{name}", "nobody"}}) {
    for (auto p = pattern.find(from); p != std::string::npos; p = pattern.find(from)) pattern.replace(p, from.size(), to);
  }
  return pattern;
}

TEST(Roles, RouterMatchesApiTable) {
  olivia::test::TempDir models;
  ServerConfig cfg;
  cfg.model_dir = olivia::test::write_lite_model(models / "v0001").string();
  olivia::test::ServerFixture f(cfg);
  // The operator console's static files (routes_web.cpp) are public when present.
  const std::set<std::pair<std::string, std::string>> optional_public = {{"GET", "/"}, {"GET", "/web/{file}"}};
  std::map<std::pair<std::string, std::string>, Role> routed;
  for (const auto& r : f.app().router().routes()) {
    if (optional_public.count({r.method, r.pattern})) {
      EXPECT_EQ(r.role, Role::kNone) << r.pattern;
      continue;
    }
    routed[{r.method, r.pattern}] = r.role;
  }
  EXPECT_EQ(routed, kExpected);
}

TEST(Roles, EachRoleReachesExactlyItsRoutes) {
  olivia::test::TempDir models;
  ServerConfig cfg;
  cfg.model_dir = olivia::test::write_lite_model(models / "v0001").string();
  olivia::test::ServerFixture f(cfg, true,
                                {{Role::kRobot, "t-robot"}, {Role::kOperator, "t-operator"}, {Role::kAdmin, "t-admin"}});
  std::map<Role, std::string> tokens;
  for (Role r : {Role::kRobot, Role::kOperator, Role::kAdmin}) tokens[r] = f.token(std::string("t-") + role_name(r));
  auto c = f.client();
  int checked = 0;
  for (const auto& route : f.app().router().routes()) {
    const auto path = concrete(route.pattern);
    auto send = [&](const std::string& token) {
      httplib::Headers h;
      if (!token.empty()) h.emplace("Authorization", "Bearer " + token);
      if (route.method == "GET") return c.Get(path.c_str(), h);
      if (route.method == "DELETE") return c.Delete(path.c_str(), h);
      if (route.method == "PATCH") return c.Patch(path.c_str(), h, "", "application/json");
      return c.Post(path.c_str(), h, "", "application/json");
    };
    if (route.role != Role::kNone) {
      auto anon = send("");
      ASSERT_TRUE(anon) << path;
      EXPECT_EQ(anon->status, 401) << route.method << " " << path;
      auto bogus = send("olv_0000000000000000000000000000000000000000");
      EXPECT_EQ(bogus->status, 401) << route.method << " " << path;
    }
    for (const auto& [role, token] : tokens) {
      auto res = send(token);
      ASSERT_TRUE(res) << route.method << " " << path;
      const bool allowed = static_cast<int>(role) >= static_cast<int>(route.role);
      if (allowed) {
        EXPECT_NE(res->status, 401) << route.method << " " << path << " as " << role_name(role);
        EXPECT_NE(res->status, 403) << route.method << " " << path << " as " << role_name(role) << ": " << res->body;
      } else {
        EXPECT_EQ(res->status, 403) << route.method << " " << path << " as " << role_name(role);
      }
      EXPECT_LT(res->status, 500) << route.method << " " << path << ": " << res->body;
      ++checked;
    }
  }
  EXPECT_EQ(checked, static_cast<int>(3 * f.app().router().routes().size()));
}

TEST(Roles, AdminCreatesAndRevokesTokensOverTheApi) {
  olivia::test::TempDir models;
  ServerConfig cfg;
  cfg.model_dir = olivia::test::write_lite_model(models / "v0001").string();
  olivia::test::ServerFixture f(cfg, true, {{Role::kAdmin, "root"}});
  const auto admin = f.token("root");
  auto c = f.client();
  httplib::Headers h{{"Authorization", "Bearer " + admin}};
  auto created = c.Post("/v1/tokens", h, R"({"role": "robot", "name": "jackal-7"})", "application/json");
  ASSERT_EQ(created->status, 201) << created->body;
  const std::string robot = nlohmann::json::parse(created->body)["token"];
  auto list = c.Get("/v1/tokens", h);
  EXPECT_EQ(list->body.find(robot), std::string::npos);  // never listed
  httplib::Headers rh{{"Authorization", "Bearer " + robot}};
  EXPECT_EQ(c.Get("/v1/models", rh)->status, 200);
  EXPECT_EQ(c.Get("/v1/images", rh)->status, 403);
  EXPECT_EQ(c.Delete("/v1/tokens/jackal-7", h)->status, 200);
  EXPECT_EQ(c.Get("/v1/models", rh)->status, 401);
  EXPECT_EQ(c.Post("/v1/tokens", h, R"({"role": "root", "name": "x"})", "application/json")->status, 400);
}

}  // namespace
}  // namespace olivia::server
