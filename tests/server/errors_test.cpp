#include <gtest/gtest.h>

#include "olivia/server/http_types.hpp"

namespace olivia::server {
namespace {

nlohmann::json body(const Response& r) { return nlohmann::json::parse(r.body); }

TEST(ErrorJson, HasCodeTypeMessageAndStatusEqualsCode) {
  auto r = error_response(ErrorKind::kInvalidArgument, "lidar: expected float32 xyz triples, got 1001 bytes");
  EXPECT_EQ(r.status, 400);
  auto j = body(r);
  EXPECT_EQ(j["error"]["code"], 400);
  EXPECT_EQ(j["error"]["type"], "invalid_request");
  EXPECT_EQ(j["error"]["message"], "lidar: expected float32 xyz triples, got 1001 bytes");
}

TEST(ErrorJson, TableCoversTheApiTypes) {
  struct Case {
    ErrorKind kind;
    int status;
    const char* type;
  } cases[] = {{ErrorKind::kUnauthorized, 401, "unauthorized"}, {ErrorKind::kForbidden, 403, "forbidden"},
               {ErrorKind::kNotFound, 404, "not_found"},         {ErrorKind::kConflict, 409, "conflict"},
               {ErrorKind::kTooLarge, 413, "payload_too_large"}, {ErrorKind::kUnsupported, 415, "unsupported_media_type"},
               {ErrorKind::kOverloaded, 429, "overloaded"},      {ErrorKind::kUnavailable, 503, "overloaded"}};
  for (const auto& c : cases) {
    auto r = error_response(c.kind, "m");
    EXPECT_EQ(r.status, c.status);
    EXPECT_EQ(body(r)["error"]["type"], c.type);
  }
}

TEST(ErrorJson, OverloadCarriesRetryAfter) {
  for (auto kind : {ErrorKind::kOverloaded, ErrorKind::kUnavailable}) {
    auto r = error_response(kind, "busy");
    bool found = false;
    for (const auto& [k, v] : r.headers) found |= k == "Retry-After";
    EXPECT_TRUE(found);
  }
}

TEST(ErrorJson, InternalErrorsDoNotLeakDetails) {
  std::string detail;
  auto r = error_response_for_exception(std::make_exception_ptr(std::runtime_error("/secret/path: boom")), &detail);
  EXPECT_EQ(r.status, 500);
  EXPECT_EQ(body(r)["error"]["message"], "internal error");
  EXPECT_EQ(r.body.find("secret"), std::string::npos);
  EXPECT_EQ(detail, "/secret/path: boom");
  auto io = error_response(ErrorKind::kIo, "disk /var/x failed");
  EXPECT_EQ(io.status, 500);
  EXPECT_EQ(io.body.find("/var/x"), std::string::npos);
}

TEST(ErrorJson, JsonTypeErrorsBecome400) {
  std::exception_ptr ep;
  try {
    auto j = nlohmann::json::parse(R"({"k": "text"})");
    (void)j.at("k").get<int>();
  } catch (...) {
    ep = std::current_exception();
  }
  auto r = error_response_for_exception(ep, nullptr);
  EXPECT_EQ(r.status, 400);
}

TEST(Router, MatchesCapturesAndReports405) {
  Router router;
  auto ok = [](Request&) { return Response::json({{"ok", true}}); };
  router.add({"GET", "/v1/images/{id}", Role::kOperator, "image", ok});
  router.add({"DELETE", "/v1/images/{id}", Role::kOperator, "image_delete", ok});
  router.add({"POST", "/v1/captions:import", Role::kOperator, "import", ok});
  std::map<std::string, std::string> params;
  auto m = router.match("GET", "/v1/images/42", params);
  ASSERT_NE(m.route, nullptr);
  EXPECT_EQ(m.route->name, "image");
  EXPECT_EQ(params["id"], "42");
  m = router.match("PUT", "/v1/images/42", params);
  EXPECT_EQ(m.route, nullptr);
  EXPECT_EQ(m.allowed, (std::vector<std::string>{"GET", "DELETE"}));
  m = router.match("GET", "/v1/images/42/extra", params);
  EXPECT_EQ(m.route, nullptr);
  EXPECT_TRUE(m.allowed.empty());
  m = router.match("POST", "/v1/captions:import", params);
  ASSERT_NE(m.route, nullptr);
  m = router.match("HEAD", "/v1/images/1", params);
  ASSERT_NE(m.route, nullptr);
}

}  // namespace
}  // namespace olivia::server
