// A full disk as a named condition (issue 17, item 11), with the data directory on a
// small tmpfs filled to the last page: writes answer 507 naming the data directory and
// the log carries the OS error; /readyz stays 200 with "store": "full" and plans go on;
// /metrics shows the free bytes; once the filler is deleted, writes work again with
// nothing to reset. Needs mount(2) (root or CAP_SYS_ADMIN); skipped where not permitted.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/mount.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <sstream>
#include <thread>

#include "daemon_helpers.hpp"
#include "olivia/server/app.hpp"
#include "sql.hpp"  // the test writes the file directly, as an outside process would
#include "olivia/store/database.hpp"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using olivia::server::App;
using olivia::server::Response;
using olivia::server::ServerConfig;
using olivia::test::b64;
using olivia::test::body_json;
using olivia::test::call;

// A tmpfs of `size` on `dir`, unmounted (lazily) when this goes.
class TmpfsMount {
 public:
  TmpfsMount(const fs::path& dir, const char* size) : dir_(dir) {
    fs::create_directories(dir);
    const std::string opts = std::string("size=") + size;
    mounted_ = ::mount("tmpfs", dir.c_str(), "tmpfs", 0, opts.c_str()) == 0;
    if (!mounted_) why_ = std::strerror(errno);
  }
  ~TmpfsMount() {
    if (mounted_) ::umount2(dir_.c_str(), MNT_DETACH);
  }
  TmpfsMount(const TmpfsMount&) = delete;
  TmpfsMount& operator=(const TmpfsMount&) = delete;
  bool mounted() const { return mounted_; }
  const std::string& why() const { return why_; }

 private:
  fs::path dir_;
  bool mounted_ = false;
  std::string why_;
};

// Writes `file` until the file system refuses with ENOSPC; true when it did.
bool fill_up(const fs::path& file) {
  const int fd = ::open(file.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return false;
  const std::string chunk(64 * 1024, 'x');
  int err = 0;
  for (std::size_t want = chunk.size(); want > 0;) {
    const ssize_t n = ::write(fd, chunk.data(), want);
    if (n < 0) {
      err = errno;
      if (err != ENOSPC) break;
      want /= 2;  // the last pages: smaller writes until not even one byte fits
      if (want == 0) break;
    }
  }
  ::close(fd);
  return err == ENOSPC;
}

// The value of an unlabelled series in Prometheus text, or -1 when absent.
double metric(const std::string& text, const std::string& name) {
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    if (line.rfind(name + " ", 0) == 0) return std::stod(line.substr(name.size() + 1));
  }
  return -1;
}

std::string image_body(std::uint64_t seed) {
  return json{{"image", b64(olivia::test::synthetic_frame(seed))}}.dump();
}

std::string caption_body(const std::string& text) {
  return json{{"long", text + ", keep to the right"}, {"short", text}, {"source", "operator:alice"}}
      .dump();
}

TEST(DiskFull, WritesAnswer507WhilePlansGoOnAndResumeOnceSpaceIsBack) {
  olivia::test::TempDir dir{"olivia-disk-full"};
  TmpfsMount mnt(dir / "mnt", "4m");
  if (!mnt.mounted())
    GTEST_SKIP() << "cannot mount a tmpfs here (" << mnt.why() << "): needs root or CAP_SYS_ADMIN";
  olivia::test::write_lite_model(dir / "v0001", 7,
                                 {"a person walks on the left, keep right", "an empty hallway"});
  ServerConfig c;
  c.data_dir = (dir / "mnt" / "data").string();
  c.model_dir = (dir / "v0001").string();
  c.llu_dedup_cosine = 1.0;
  auto app = std::make_unique<App>(c);
  app->start_model_load();
  app->wait_model_load();

  auto first = call(*app, "POST", "/v1/images", image_body(1));
  ASSERT_EQ(first.status, 201) << first.body;
  const auto image_id = body_json(first)["images"][0]["id"].get<std::int64_t>();
  // An empty WAL, so that the next database write needs new pages too.
  olivia::store::Connection(fs::path(c.data_dir) / "olivia.db", false)
      .exec("PRAGMA wal_checkpoint(TRUNCATE)");
  const auto filler = dir / "mnt" / "filler";
  ASSERT_TRUE(fill_up(filler));

  // Writes: 507 naming the data directory; the log line has the OS error.
  testing::internal::CaptureStderr();
  const auto upload = call(*app, "POST", "/v1/images", image_body(2));
  const std::string log = testing::internal::GetCapturedStderr();
  ASSERT_EQ(upload.status, 507) << upload.body;
  EXPECT_EQ(body_json(upload)["error"]["type"], "insufficient_storage");
  EXPECT_NE(body_json(upload)["error"]["message"].get<std::string>().find(c.data_dir),
            std::string::npos)
      << upload.body;
  EXPECT_NE(log.find(std::strerror(ENOSPC)), std::string::npos) << log;
  const auto path = "/v1/images/" + std::to_string(image_id) + "/captions";
  testing::internal::CaptureStderr();
  const auto caption = call(*app, "POST", path, caption_body("a corridor"));
  const std::string db_log = testing::internal::GetCapturedStderr();
  EXPECT_EQ(caption.status, 507) << caption.body;
  EXPECT_NE(db_log.find(std::strerror(ENOSPC)), std::string::npos)
      << db_log;  // SQLite's write, too
  const std::string jsonl =
      json{{"image_id", image_id}, {"long", "a door on the left"}, {"short", "door"}}.dump() + "\n";
  const auto import = call(*app, "POST", "/v1/captions:import", jsonl, "", "application/x-ndjson");
  EXPECT_EQ(import.status, 507) << import.body;

  // Still ready for plans, with the store named as full; the metrics say so.
  auto ready = call(*app, "GET", "/readyz");
  ASSERT_EQ(ready.status, 200) << ready.body;
  EXPECT_EQ(body_json(ready)["store"], "full") << ready.body;
  EXPECT_NE(body_json(ready)["store_message"].get<std::string>().find(c.data_dir),
            std::string::npos)
      << ready.body;
  auto metrics = call(*app, "GET", "/metrics").body;
  EXPECT_GE(metric(metrics, "olivia_data_free_bytes"), 0) << metrics;
  EXPECT_LT(metric(metrics, "olivia_data_free_bytes"), 64 * 1024) << metrics;
  EXPECT_EQ(metric(metrics, "olivia_store_full"), 1);
  const auto plan = call(*app, "POST", "/v1/plan", olivia::test::plan_body(3).dump());
  EXPECT_EQ(plan.status, 200) << plan.body;

  // Space back: the same writes succeed, and /readyz and /metrics follow within seconds.
  fs::remove(filler);
  const auto again = call(*app, "POST", "/v1/images", image_body(2));
  EXPECT_EQ(again.status, 201) << again.body;
  EXPECT_EQ(call(*app, "POST", path, caption_body("a corridor")).status, 201);
  EXPECT_EQ(call(*app, "POST", "/v1/captions:import", jsonl, "", "application/x-ndjson").status,
            201);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(4);
  do {
    ready = call(*app, "GET", "/readyz");
    if (body_json(ready).value("store", "") == "ok") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  } while (std::chrono::steady_clock::now() < deadline);
  EXPECT_EQ(ready.status, 200);
  EXPECT_EQ(body_json(ready)["store"], "ok") << ready.body;
  EXPECT_FALSE(body_json(ready).contains("store_message"));
  metrics = call(*app, "GET", "/metrics").body;
  EXPECT_GT(metric(metrics, "olivia_data_free_bytes"), 1024 * 1024) << metrics;
  EXPECT_EQ(metric(metrics, "olivia_store_full"), 0);
  app.reset();  // before the tmpfs goes
}

}  // namespace
