// model/base (olivia_base): the error base, base64, SHA-256 and durable file writes.
#include <gtest/gtest.h>

#include <algorithm>
#include <cerrno>
#include <random>
#include <set>
#include <thread>
#include <vector>

#include "olivia/base/base64.hpp"
#include "olivia/base/error.hpp"
#include "olivia/base/file_io.hpp"
#include "olivia/base/sha256.hpp"
#include "test_support.hpp"

namespace olivia {
namespace {

namespace fs = std::filesystem;
using namespace std::string_literals;

std::vector<std::string> names_in(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

TEST(ErrorKindName, EveryKindHasItsOwnName) {
  std::set<std::string> names;
  for (int k = static_cast<int>(ErrorKind::kInvalidArgument); k <= static_cast<int>(ErrorKind::kInternal); ++k) {
    const std::string name = error_kind_name(static_cast<ErrorKind>(k));
    EXPECT_FALSE(name.empty()) << k;
    names.insert(name);
  }
  EXPECT_EQ(names.size(), static_cast<std::size_t>(ErrorKind::kInternal) + 1);
  EXPECT_STREQ(error_kind_name(ErrorKind::kNotFound), "not_found");
  const IoError e("cannot write x", ENOSPC);
  EXPECT_EQ(e.kind(), ErrorKind::kIo);
  EXPECT_EQ(e.os_error(), ENOSPC);
}

TEST(Base64, KnownVectorsAndRoundTrip) {
  // RFC 4648, section 10.
  const std::pair<const char*, const char*> vectors[] = {{"", ""},         {"f", "Zg=="},         {"fo", "Zm8="},
                                                         {"foo", "Zm9v"},  {"foob", "Zm9vYg=="},  {"fooba", "Zm9vYmE="},
                                                         {"foobar", "Zm9vYmFy"}};
  for (const auto& [plain, encoded] : vectors) {
    EXPECT_EQ(base64_encode(plain), encoded);
    EXPECT_EQ(base64_decode(encoded), std::optional<std::string>(plain)) << encoded;
  }
  std::mt19937 rng(7);
  for (std::size_t n = 0; n < 200; ++n) {
    std::string bytes(n, '\0');
    for (auto& c : bytes) c = static_cast<char>(rng() & 0xff);
    EXPECT_EQ(base64_decode(base64_encode(bytes)), std::optional<std::string>(bytes)) << n;
  }
}

TEST(Base64, DecodesWhatEncodersWrite) {
  const std::string bytes = "\xfb\xff\xfe binary \x00 bytes?"s;
  const std::string plain = base64_encode(bytes);
  ASSERT_NE(plain.find_first_of("+/"), std::string::npos);  // the test needs both alphabets to differ
  std::string unpadded = plain;
  while (!unpadded.empty() && unpadded.back() == '=') unpadded.pop_back();
  std::string wrapped;
  for (std::size_t i = 0; i < plain.size(); i += 8) wrapped += plain.substr(i, 8) + "\r\n";
  std::string urlsafe = unpadded;
  for (auto& c : urlsafe) c = c == '+' ? '-' : c == '/' ? '_' : c;
  for (const auto& text : {plain, unpadded, wrapped, urlsafe, " \t" + plain + "\n"}) {
    EXPECT_EQ(base64_decode(text), std::optional<std::string>(bytes)) << text;
  }
}

TEST(Base64, RefusesBadInputAndSaysWhere) {
  std::size_t at = 99;
  EXPECT_FALSE(base64_decode("TW!u", &at));
  EXPECT_EQ(at, 2u);
  EXPECT_FALSE(base64_decode("TWFu TWFu*", &at));  // past the fast path
  EXPECT_EQ(at, 9u);
  EXPECT_FALSE(base64_decode("Zg==Zg==", &at));  // data after the padding
  EXPECT_EQ(at, 4u);
  EXPECT_FALSE(base64_decode("TWFuQ", &at));  // one character left over: 6 bits, not a byte
  EXPECT_EQ(at, 5u);
  EXPECT_FALSE(base64_decode("Zg===", &at));  // too much padding
  EXPECT_EQ(at, 5u);
  EXPECT_FALSE(base64_decode("Zm9v\xc3\xa9"));  // a non-ASCII byte
  EXPECT_TRUE(base64_decode("Zg==\n"));          // whitespace after the padding is fine
}

TEST(Sha256, KnownDigests) {
  // FIPS 180-2, appendix B.
  EXPECT_EQ(sha256_hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha256_hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(sha256_hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  // A file read in several blocks: a million 'a' (the long message).
  test::TempDir dir("olivia-sha");
  test::write_file(dir / "a.txt", std::string(1000000, 'a'));
  EXPECT_EQ(file_sha256_hex(dir / "a.txt"), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  EXPECT_EQ(file_sha256_hex(dir / "a.txt"), sha256_hex(std::string(1000000, 'a')));
  try {
    file_sha256_hex(dir / "missing");
    ADD_FAILURE() << "no error for a missing file";
  } catch (const IoError& e) {
    EXPECT_EQ(e.os_error(), ENOENT);
    EXPECT_NE(std::string(e.what()).find("missing"), std::string::npos) << e.what();
  }
  EXPECT_THROW(file_sha256_hex(dir.path()), IoError);  // a directory cannot be read
}

TEST(WriteFileAtomic, WritesReplacesAndLeavesNoTemporary) {
  test::TempDir dir("olivia-atomic");
  const auto p = dir / "blob.bin";
  const std::string first("first\0bytes", 11);
  write_file_atomic(p, first);
  EXPECT_EQ(test::read_file(p), first);
  EXPECT_EQ(names_in(dir.path()), std::vector<std::string>{"blob.bin"});
  write_file_atomic(p, "second, longer than the first");
  EXPECT_EQ(test::read_file(p), "second, longer than the first");
  write_file_atomic(p, "");
  EXPECT_EQ(fs::file_size(p), 0u);
  EXPECT_EQ(names_in(dir.path()), std::vector<std::string>{"blob.bin"});
}

TEST(WriteFileAtomic, FailuresCarryTheErrnoAndLeaveNothingBehind) {
  test::TempDir dir("olivia-atomic");
  try {
    write_file_atomic(dir / "no-such-dir" / "x", "bytes");
    ADD_FAILURE() << "no error for a missing directory";
  } catch (const IoError& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kIo);
    EXPECT_EQ(e.os_error(), ENOENT);
    EXPECT_NE(std::string(e.what()).find("no-such-dir"), std::string::npos) << e.what();
  }
  // The rename fails (a directory is in the way): the temporary file goes, the directory stays.
  fs::create_directory(dir / "taken");
  test::write_file(dir / "taken" / "inside", "x");
  try {
    write_file_atomic(dir / "taken", "bytes");
    ADD_FAILURE() << "no error for a directory in the way";
  } catch (const IoError& e) {
    EXPECT_NE(e.os_error(), 0);
  }
  EXPECT_EQ(names_in(dir.path()), std::vector<std::string>{"taken"});
  EXPECT_EQ(test::read_file(dir / "taken" / "inside"), "x");
}

TEST(WriteFileAtomic, ConcurrentWritersNeverMixTheirBytes) {
  test::TempDir dir("olivia-atomic");
  const auto p = dir / "shared";
  std::vector<std::string> contents;
  for (char c = 'a'; c < 'a' + 8; ++c) contents.emplace_back(1 << 16, c);
  std::vector<std::thread> writers;
  for (const auto& bytes : contents) {
    writers.emplace_back([&p, &bytes] {
      for (int i = 0; i < 5; ++i) write_file_atomic(p, bytes);
    });
  }
  for (auto& t : writers) t.join();
  const std::string last = test::read_file(p);
  EXPECT_NE(std::find(contents.begin(), contents.end(), last), contents.end());
  EXPECT_EQ(names_in(dir.path()), std::vector<std::string>{"shared"});
}

TEST(FileIo, SyncedWritesReadsAndFsyncs) {
  test::TempDir dir("olivia-fileio");
  write_file_synced(dir / "a", "in place");
  EXPECT_EQ(read_file(dir / "a"), "in place");
  write_file_synced(dir / "a", "x");  // truncated first
  EXPECT_EQ(read_file(dir / "a"), "x");
  const std::string big(300000, 'z');  // more than one read block
  write_file_atomic(dir / "big", big);
  EXPECT_EQ(read_file(dir / "big"), big);
  EXPECT_NO_THROW(fsync_file(dir / "a"));
  EXPECT_NO_THROW(fsync_directory(dir.path()));
  EXPECT_NO_THROW(fsync_directory(dir / "missing"));  // best effort
  for (auto fn : {+[](const fs::path& p) { (void)read_file(p); }, +[](const fs::path& p) { fsync_file(p); },
                  +[](const fs::path& p) { write_file_synced(p / "x", "y"); }}) {
    try {
      fn(dir / "missing");
      ADD_FAILURE() << "no error for a missing path";
    } catch (const IoError& e) {
      EXPECT_EQ(e.os_error(), ENOENT) << e.what();
    }
  }
}

}  // namespace
}  // namespace olivia
