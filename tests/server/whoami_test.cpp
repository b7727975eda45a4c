// GET /v1/whoami (issue 17, item 10): the caller's role and token name as App::handle
// resolved them, so that a client (the console) asks instead of guessing from a 403.
#include <gtest/gtest.h>

#include <fstream>

#include "daemon_helpers.hpp"
#include "olivia/server/app.hpp"

namespace {

using nlohmann::json;
using olivia::server::App;
using olivia::server::ServerConfig;
using olivia::test::body_json;
using olivia::test::call;

// An App on a fresh data directory (no model: whoami needs none), with the given token
// file lines, or without tokens (loopback development) when there are none.
struct WhoApp {
  olivia::test::TempDir dir{"olivia-whoami"};
  std::unique_ptr<App> app;
  explicit WhoApp(const std::string& token_lines = "") {
    ServerConfig c;
    c.data_dir = (dir / "data").string();
    if (!token_lines.empty()) {
      std::ofstream(dir / "tokens") << token_lines;
      c.tokens_file = (dir / "tokens").string();
    }
    app = std::make_unique<App>(c);
  }
};

const std::string kRobot = "olv_robot_9f3a61c0d2e4b7a8c1d0";
const std::string kOperator = "olv_oper_5b2e8d71a9c3f046e1b2";
const std::string kAdmin = "olv_admin_73c9e0a4b1d8f2e65a07";

TEST(WhoAmI, EachTokenIsNamedBackWithItsRole) {
  WhoApp w("robot jackal-3 " + kRobot + "\noperator alice " + kOperator + "\nadmin root-ops " +
           kAdmin + "\n");
  for (const auto& [token, role, name] :
       {std::tuple{kRobot, "robot", "jackal-3"}, std::tuple{kOperator, "operator", "alice"},
        std::tuple{kAdmin, "admin", "root-ops"}}) {
    const auto r = call(*w.app, "GET", "/v1/whoami", "", token);
    ASSERT_EQ(r.status, 200) << r.body;
    EXPECT_EQ(body_json(r), (json{{"role", role}, {"token", name}, {"auth", "tokens"}})) << r.body;
  }
}

TEST(WhoAmI, AnUnknownOrMissingTokenIs401) {
  WhoApp w("robot jackal-3 " + kRobot + "\n");
  for (const std::string token : {"", "olv_not_a_token_of_this_daemon"}) {
    const auto r = call(*w.app, "GET", "/v1/whoami", "", token);
    EXPECT_EQ(r.status, 401) << r.body;
    EXPECT_EQ(body_json(r)["error"]["type"], "unauthorized");
  }
}

TEST(WhoAmI, WithoutTokensTheImplicitRoleAndNoName) {
  WhoApp w;
  const auto r = call(*w.app, "GET", "/v1/whoami");
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(body_json(r), (json{{"role", "admin"}, {"token", nullptr}, {"auth", "none"}}))
      << r.body;
}

}  // namespace
