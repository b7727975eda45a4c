// server/src/multipart.cpp: the daemon's own multipart/form-data splitter.
#include "olivia/server/multipart.hpp"

#include <gtest/gtest.h>

namespace olivia::server {
namespace {

const std::string kBoundary = "----formdata-undici-0123456789";
// Binary content with CRLFs, dashes and a NUL that are not a delimiter.
const char kBinary[] = "\x89PNG\r\n--not-a-boundary\r\n\0bytes";
const std::string kContent(kBinary, sizeof kBinary - 1);

std::string two_parts(const std::string& tail) {
  return "--" + kBoundary + "\r\n" +
         "Content-Disposition: form-data; name=\"image\"; filename=\"frame.png\"\r\n"
         "Content-Type: image/png\r\n\r\n" +
         kContent + "\r\n--" + kBoundary + "\r\n" +
         "Content-Disposition: form-data; name=\"goal\"\r\n\r\n" + R"({"x": 1, "y": 0})" + "\r\n--" + kBoundary +
         "--" + tail;
}

TEST(Multipart, TheCloseDelimiterNeedsNoCrlfAfterIt) {
  // Node 18's fetch ends here (RFC 2046 allows it); cpp-httplib 0.11 answered 400.
  for (const std::string tail : {"", "\r\n", "\r\nan epilogue\r\n", "  \r\n"}) {
    const auto parts = parse_multipart(two_parts(tail), kBoundary);
    ASSERT_EQ(parts.size(), 2u) << tail;
    EXPECT_EQ(parts[0].name, "image");
    EXPECT_EQ(parts[0].filename, "frame.png");
    EXPECT_EQ(parts[0].content_type, "image/png");
    EXPECT_EQ(parts[0].content, kContent);
    EXPECT_EQ(parts[1].name, "goal");
    EXPECT_EQ(parts[1].content, R"({"x": 1, "y": 0})");
  }
}

TEST(Multipart, PreamblePaddingAndEmptyParts) {
  const std::string body = "a preamble\r\n--" + kBoundary + " \t\r\n" +
                           "content-disposition: form-data; name=empty\r\n\r\n" + "\r\n--" + kBoundary + "--";
  const auto parts = parse_multipart(body, kBoundary);
  ASSERT_EQ(parts.size(), 1u);
  EXPECT_EQ(parts[0].name, "empty");
  EXPECT_EQ(parts[0].content, "");
}

TEST(Multipart, MalformedBodiesAreRefusedWithTheReason) {
  auto reason = [](const std::string& body) {
    try {
      parse_multipart(body, kBoundary);
    } catch (const HttpError& e) {
      EXPECT_EQ(e.kind(), ErrorKind::kInvalidArgument);
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  const std::string open = "--" + kBoundary + "\r\nContent-Disposition: form-data; name=\"a\"\r\n\r\nxyz";
  EXPECT_NE(reason(open).find("without its closing boundary"), std::string::npos);
  EXPECT_NE(reason("no boundary at all").find("no boundary"), std::string::npos);
  EXPECT_NE(reason("--" + kBoundary + "\r\nContent-Type: text/plain\r\n\r\nx\r\n--" + kBoundary + "--")
                .find("no Content-Disposition"),
            std::string::npos);
  EXPECT_NE(reason("--" + kBoundary + "\r\nContent-Disposition: form-data\r\n\r\nx\r\n--" + kBoundary + "--")
                .find("without a name"),
            std::string::npos);
  EXPECT_NE(reason("--" + kBoundary + "junk\r\n").find("not followed by CRLF"), std::string::npos);
  std::string many;
  for (int i = 0; i < 300; ++i) many += "--" + kBoundary + "\r\nContent-Disposition: form-data; name=p\r\n\r\nv\r\n";
  many += "--" + kBoundary + "--";
  EXPECT_NE(reason(many).find("more than 256 parts"), std::string::npos);
}

TEST(Multipart, TheBoundaryComesFromTheContentType) {
  EXPECT_EQ(multipart_boundary("multipart/form-data; boundary=abc"), "abc");
  EXPECT_EQ(multipart_boundary("multipart/form-data; charset=utf-8; boundary=\"a;b c\""), "a;b c");
  EXPECT_EQ(multipart_boundary("multipart/form-data; BOUNDARY=x1"), "x1");
  EXPECT_FALSE(multipart_boundary("multipart/form-data"));
  EXPECT_FALSE(multipart_boundary("multipart/form-data; boundary="));
  EXPECT_FALSE(multipart_boundary("multipart/form-data; boundary=" + std::string(71, 'b')));
}

}  // namespace
}  // namespace olivia::server
