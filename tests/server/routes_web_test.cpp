// The console's static-file routes: content types, the flat folder, and every way of
// climbing out of it refused (through App::handle and over a real socket).
#include "olivia/server/routes_web.hpp"

// Before any socket or httplib header: <resolv.h> defines a macro `_res` that breaks
// Eigen's headers (pulled in by app.hpp) when they come after it.
#include "olivia/server/app.hpp"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <unistd.h>

#include "server_fixture.hpp"

namespace olivia::server {
namespace {

using olivia::test::ServerFixture;
using olivia::test::TempDir;
using olivia::test::write_file;

// A console folder with a few files, and a secret next to it that must stay unreachable.
struct WebTree {
  TempDir root{"olivia-web"};
  std::filesystem::path web = root / "web";
  WebTree() {
    std::filesystem::create_directories(web / "sub");
    write_file(web / "index.html", "<!doctype html><title>console</title>");
    write_file(web / "app.js", "export const x = 1;\n");
    write_file(web / "style.css", "body{}");
    write_file(web / "icon.svg", "<svg xmlns='http://www.w3.org/2000/svg'/>");
    write_file(web / "sub" / "deep.js", "nested");
    write_file(web / ".hidden", "dot file");
    write_file(root / "secret.txt", "TOP-SECRET");
    std::filesystem::create_symlink(root / "secret.txt", web / "link.txt");
  }
  ServerConfig config() const {
    ServerConfig c;
    c.web_dir = web.string();
    return c;
  }
};

std::string header(const httplib::Result& r, const char* name) { return r->get_header_value(name); }

std::string raw_get(int port, const std::string& target) {
  int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    ::close(fd);
    return "";
  }
  const std::string req = "GET " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n";
  ::send(fd, req.data(), req.size(), MSG_NOSIGNAL);
  timeval tv{2, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  std::string out;
  char buf[4096];
  ssize_t n;
  while ((n = ::recv(fd, buf, sizeof buf, 0)) > 0) out.append(buf, static_cast<std::size_t>(n));
  ::close(fd);
  return out;
}

TEST(RoutesWeb, ContentTypesByExtension) {
  EXPECT_EQ(web_content_type("index.html"), "text/html; charset=utf-8");
  EXPECT_EQ(web_content_type("app.js"), "text/javascript; charset=utf-8");
  EXPECT_EQ(web_content_type("APP.MJS"), "text/javascript; charset=utf-8");
  EXPECT_EQ(web_content_type("style.css"), "text/css; charset=utf-8");
  EXPECT_EQ(web_content_type("icon.svg"), "image/svg+xml");
  EXPECT_EQ(web_content_type("shot.png"), "image/png");
  EXPECT_EQ(web_content_type("blob"), "application/octet-stream");
  EXPECT_EQ(web_content_type("x.exe"), "application/octet-stream");
}

TEST(RoutesWeb, FileNameAlphabet) {
  EXPECT_TRUE(web_file_name_ok("app.js"));
  EXPECT_TRUE(web_file_name_ok("view-jobs_2.js"));
  for (const char* bad : {"", ".", "..", ".hidden", "a/b", "a\\b", "a b", "a%2e", "caf\xc3\xa9.js"}) {
    EXPECT_FALSE(web_file_name_ok(bad)) << bad;
  }
  EXPECT_FALSE(web_file_name_ok(std::string("a\0b", 3)));
  EXPECT_FALSE(web_file_name_ok(std::string(129, 'a')));
}

TEST(RoutesWeb, ServesIndexAndFilesWithTheirTypes) {
  WebTree t;
  ServerFixture f(t.config(), false);
  auto c = f.client();
  auto index = c.Get("/");
  ASSERT_TRUE(index);
  EXPECT_EQ(index->status, 200);
  EXPECT_EQ(index->body, "<!doctype html><title>console</title>");
  EXPECT_EQ(header(index, "Content-Type"), "text/html; charset=utf-8");
  EXPECT_NE(header(index, "Content-Security-Policy").find("default-src 'self'"), std::string::npos);
  EXPECT_EQ(header(index, "X-Content-Type-Options"), "nosniff");
  auto js = c.Get("/web/app.js");
  ASSERT_TRUE(js);
  EXPECT_EQ(js->status, 200);
  EXPECT_EQ(js->body, "export const x = 1;\n");
  EXPECT_EQ(header(js, "Content-Type"), "text/javascript; charset=utf-8");
  EXPECT_EQ(header(c.Get("/web/style.css"), "Content-Type"), "text/css; charset=utf-8");
  EXPECT_EQ(header(c.Get("/web/icon.svg"), "Content-Type"), "image/svg+xml");
  EXPECT_EQ(c.Get("/web/index.html")->status, 200);
  // HEAD answers like GET, without a body.
  auto head = c.Head("/web/app.js");
  ASSERT_TRUE(head);
  EXPECT_EQ(head->status, 200);
  EXPECT_TRUE(head->body.empty());
}

TEST(RoutesWeb, ETagRevalidationAnswers304) {
  WebTree t;
  ServerFixture f(t.config(), false);
  auto c = f.client();
  auto first = c.Get("/web/app.js");
  ASSERT_TRUE(first);
  const auto etag = header(first, "ETag");
  ASSERT_FALSE(etag.empty());
  EXPECT_EQ(header(first, "Cache-Control"), "no-cache");
  auto again = c.Get("/web/app.js", {{"If-None-Match", etag}});
  ASSERT_TRUE(again);
  EXPECT_EQ(again->status, 304);
  EXPECT_TRUE(again->body.empty());
  // A changed file gets a new tag and a full answer.
  write_file(t.web / "app.js", "export const x = 22;\n");
  auto changed = c.Get("/web/app.js", {{"If-None-Match", etag}});
  ASSERT_TRUE(changed);
  EXPECT_EQ(changed->status, 200);
  EXPECT_EQ(changed->body, "export const x = 22;\n");
}

TEST(RoutesWeb, MissingFilesAndOtherMethodsGetErrorJson) {
  WebTree t;
  ServerFixture f(t.config(), false);
  auto c = f.client();
  auto missing = c.Get("/web/nope.js");
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404);
  EXPECT_EQ(nlohmann::json::parse(missing->body)["error"]["type"], "not_found");
  EXPECT_EQ(c.Get("/web/sub")->status, 404);  // a folder is not a file
  auto post = c.Post("/web/app.js", "x", "text/plain");
  ASSERT_TRUE(post);
  EXPECT_EQ(post->status, 405);
  EXPECT_EQ(c.Delete("/")->status, 405);
}

TEST(RoutesWeb, PathTraversalIsRefusedInEveryEncoding) {
  WebTree t;
  ServerFixture f(t.config(), false);
  // Through the router directly: names a socket would carry only encoded.
  for (const std::string name : {"..", ".", ".hidden", "..%2Fsecret.txt", "a\\..\\secret.txt"}) {
    Request r;
    r.method = "GET";
    r.path = "/web/" + name;
    auto res = f.app().handle(r);
    EXPECT_TRUE(res.status == 400 || res.status == 404) << name << " -> " << res.status;
    EXPECT_EQ(res.body.find("TOP-SECRET"), std::string::npos) << name;
  }
  Request nul;
  nul.method = "GET";
  nul.path = std::string("/web/app.js\0.png", 16);
  auto nul_res = f.app().handle(nul);
  EXPECT_EQ(nul_res.status, 400);
  // Over a real socket, the way a hostile client would send them.
  for (const std::string target :
       {"/web/../secret.txt", "/web/%2e%2e/secret.txt", "/web/..%2fsecret.txt", "/web/..%2Fsecret.txt",
        "/web/%2e%2e%2fsecret.txt", "/web/sub/deep.js", "/web/sub%2fdeep.js", "/web/link.txt",
        "/web/.hidden", "/web/%2e%2e", "/web/app.js%00.png", "/../secret.txt", "/web//secret.txt",
        "/web/..\\secret.txt", "/web/%5c..%5csecret.txt"}) {
    const auto out = raw_get(f.port(), target);
    ASSERT_FALSE(out.empty()) << target;
    const bool refused = out.rfind("HTTP/1.1 400", 0) == 0 || out.rfind("HTTP/1.1 404", 0) == 0;
    EXPECT_TRUE(refused) << target << " -> " << out.substr(0, out.find('\r'));
    EXPECT_EQ(out.find("TOP-SECRET"), std::string::npos) << target;
    EXPECT_EQ(out.find("nested"), std::string::npos) << target;
  }
}

TEST(RoutesWeb, AMissingFolderAnswers404NamingTheFlag) {
  TempDir none;
  ServerConfig cfg;
  cfg.web_dir = (none / "no-such-web").string();
  ServerFixture f(cfg, false);
  auto r = f.client().Get("/");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
  EXPECT_NE(r->body.find("--web-dir"), std::string::npos) << r->body;
}

TEST(RoutesWeb, TheDefaultFolderIsTheSourceConsole) {
  ServerFixture f({}, false);
  auto r = f.client().Get("/");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  EXPECT_NE(r->body.find("<script type=\"module\""), std::string::npos);
  EXPECT_EQ(r->body.find("http://"), std::string::npos) << "the console must fetch nothing from outside";
  EXPECT_EQ(r->body.find("https://"), std::string::npos) << "the console must fetch nothing from outside";
}

}  // namespace
}  // namespace olivia::server
