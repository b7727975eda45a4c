// Crash safety of the real oliviad: the daemon is killed with SIGKILL at random moments
// of (a) caption imports, (b) a running llu_update, (c) an activation or the version
// write of an llu_update, then restarted on the same --data directory. After every kill:
// the SQLite file passes integrity_check, every caption whose request was acknowledged
// is stored with its text, the active version loads and plans, every listed version's
// directory is complete, and no job is left running under the dead process. The kill
// delays come from a seeded std::mt19937; the seed is printed (OLIVIA_CRASH_SEED sets it).
#include <gtest/gtest.h>
#include <signal.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <set>
#include <thread>

// The project headers come first: httplib.h pulls in <resolv.h>, whose `_res` macro
// breaks Eigen's headers when they are included after it.
#include "daemon_helpers.hpp"
#include "olivia/model/safetensors.hpp"
#include "olivia/store/database.hpp"
#include "sql.hpp"  // the test reads the file as an outside observer
#include "process.hpp"

#include <httplib.h>

namespace olivia::server {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;
using std::chrono::seconds;

std::uint32_t crash_seed() {
  if (const char* s = std::getenv("OLIVIA_CRASH_SEED"))
    return static_cast<std::uint32_t>(std::strtoul(s, nullptr, 10));
  return 20261213u;
}

std::string oliviad() {
  return (olivia::test::binary_dir() / "server" / "oliviad").string();
}

std::string tail(const std::string& s, std::size_t n = 4000) {
  return s.size() > n ? s.substr(s.size() - n) : s;
}

// One oliviad process on a free loopback port. A thread drains its stderr (one log line
// per request would otherwise fill the pipe and stall the daemon).
class Daemon {
 public:
  Daemon(const fs::path& data, const std::vector<std::string>& extra) {
    std::vector<std::string> args = {"--listen", "127.0.0.1:0", "--data", data.string()};
    args.insert(args.end(), extra.begin(), extra.end());
    proc_ = std::make_unique<olivia::test::ChildProcess>(oliviad(), args);
    const auto line = proc_->wait_for_line("\"listening\"", seconds(60));
    if (line.empty())
      throw std::runtime_error("oliviad did not start listening:\n" + tail(proc_->output()));
    port_ = json::parse(line)["port"].get<int>();
    drain_ = std::thread([this] {
      while (!stop_drain_) proc_->wait_for_line("\n", milliseconds(50));  // no line holds a newline
    });
  }
  ~Daemon() { kill(); }
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  // SIGKILL, at once; then reaps the process. Returns its exit status (-SIGKILL when
  // the signal ended it, which is what every trial expects).
  int kill() {
    if (killed_) return status_;
    killed_ = true;
    proc_->signal(SIGKILL);
    stop_drain_ = true;
    if (drain_.joinable()) drain_.join();
    status_ = proc_->wait(seconds(30));
    return status_;
  }
  pid_t pid() const { return proc_->pid(); }
  httplib::Client client() const {
    httplib::Client c("127.0.0.1", port_);
    c.set_connection_timeout(5, 0);
    c.set_read_timeout(120, 0);
    return c;
  }
  // Polls /readyz until 200; returns its body, or an empty object at the deadline.
  json wait_ready(seconds limit = seconds(90)) const {
    auto c = client();
    c.set_read_timeout(5, 0);
    const auto deadline = Clock::now() + limit;
    while (Clock::now() < deadline) {
      if (auto r = c.Get("/readyz"); r && r->status == 200) return json::parse(r->body);
      std::this_thread::sleep_for(milliseconds(50));
    }
    return json::object();
  }
  std::string log() const { return killed_ ? proc_->output() : std::string("(still running)"); }

 private:
  std::unique_ptr<olivia::test::ChildProcess> proc_;
  int port_ = 0;
  std::thread drain_;
  std::atomic<bool> stop_drain_{false};
  bool killed_ = false;
  int status_ = 0;
};

json get_json(const Daemon& d, const std::string& path) {
  auto c = d.client();
  auto r = c.Get(path.c_str());
  if (!r) {
    ADD_FAILURE() << "no answer to GET " << path;
    return json::object();
  }
  return json::parse(r->body, nullptr, false);
}

std::pair<int, json> post_json(const Daemon& d, const std::string& path, const std::string& body,
                               const char* type = "application/json") {
  auto c = d.client();
  auto r = c.Post(path.c_str(), body, type);
  if (!r) return {0, json::object()};
  return {r->status, json::parse(r->body, nullptr, false)};
}

fs::path db_file(const fs::path& data) {
  return data / "olivia.db";
}

// ---- what the data directory holds, read straight from the SQLite file (read-only) ----

std::string integrity_check(const fs::path& data) {
  store::Connection c(db_file(data), /*read_only=*/true);
  auto st = c.prepare("PRAGMA integrity_check");
  std::string report;
  while (st.step()) {
    if (!report.empty()) report.push_back('\n');
    report.append(st.col_text(0));
  }
  return report;
}

struct JobRow {
  std::int64_t id = 0;
  std::string state, owner, error;
  int attempts = 0;
  double progress = 0;
};

std::vector<JobRow> job_rows(store::Connection& c, const std::string& where = "1") {
  auto st = c.prepare(
      "SELECT id, state, IFNULL(lease_owner, ''), IFNULL(error, ''), attempts, progress FROM jobs "
      "WHERE " +
      where + " ORDER BY id");
  std::vector<JobRow> out;
  while (st.step()) {
    out.push_back({st.col_int(0), st.col_text(1), st.col_text(2), st.col_text(3),
                   static_cast<int>(st.col_int(4)), st.col_double(5)});
  }
  return out;
}

using Captions =
    std::map<std::int64_t, std::pair<std::string, std::string>>;  // id -> (long, short)

// Every acknowledged caption is stored with the text that was sent.
void expect_captions_stored(const fs::path& data, const Captions& acked) {
  store::Connection c(db_file(data), true);
  auto st = c.prepare("SELECT long_text, short_text FROM captions WHERE id = ?1");
  int missing = 0;
  for (const auto& [id, text] : acked) {
    st.reset();
    st.bind(1, id);
    if (!st.step()) {
      if (++missing <= 5)
        ADD_FAILURE() << "acknowledged caption " << id << " is lost: " << text.first;
      continue;
    }
    EXPECT_EQ(st.col_text(0), text.first) << "caption " << id;
    EXPECT_EQ(st.col_text(1), text.second) << "caption " << id;
  }
  EXPECT_EQ(missing, 0) << "of " << acked.size() << " acknowledged captions";
}

// Polls until no job is marked running under another process than `pid`; the new
// daemon recovers them when its job runner starts, just after the model has loaded.
void expect_jobs_recovered(const fs::path& data, pid_t pid) {
  const std::string mine = "oliviad:" + std::to_string(pid) + ":";
  std::vector<JobRow> stale;
  const auto deadline = Clock::now() + seconds(30);
  do {
    store::Connection c(db_file(data), true);
    stale.clear();
    for (auto& j : job_rows(c, "state = 'running'")) {
      if (j.owner.rfind(mine, 0) != 0) stale.push_back(j);
    }
    if (stale.empty()) return;
    std::this_thread::sleep_for(milliseconds(50));
  } while (Clock::now() < deadline);
  for (const auto& j : stale)
    ADD_FAILURE() << "job " << j.id << " is left running under " << j.owner;
}

// Every version GET /v1/models lists is complete on disk and none is a temporary
// directory; the served version is the store's active one and plans.
void expect_versions_complete(const Daemon& d, const fs::path& data, const std::string& serving) {
  auto listing = get_json(d, "/v1/models");
  ASSERT_TRUE(listing["models"].is_array()) << listing.dump();
  std::map<std::string, fs::path> dirs;
  std::string active;
  {
    store::Connection c(db_file(data), true);
    auto st = c.prepare("SELECT version, dir, active FROM models");
    while (st.step()) {
      fs::path p = st.col_text(1);
      dirs[st.col_text(0)] = p.is_absolute() ? p : data / p;
      if (st.col_int(2)) active = st.col_text(0);
    }
  }
  EXPECT_EQ(listing["serving"], serving);
  EXPECT_EQ(active, serving);
  for (const auto& m : listing["models"]) {
    const auto v = m["version"].get<std::string>();
    EXPECT_EQ(v.find(".tmp"), std::string::npos) << v;
    EXPECT_EQ(v.find(".new"), std::string::npos) << v;
    ASSERT_TRUE(dirs.count(v)) << v;
    const fs::path dir = dirs[v];
    const auto name = dir.filename().string();
    EXPECT_TRUE(name.find(".tmp") == std::string::npos && name.find(".new") == std::string::npos)
        << dir;
    for (const char* f : {"model.safetensors", "config.json", "merges.txt", "card.json"}) {
      std::error_code ec;
      EXPECT_TRUE(fs::is_regular_file(dir / f, ec) && fs::file_size(dir / f, ec) > 0)
          << v << ": " << f << " missing";
    }
    EXPECT_NO_THROW((void)model::SafetensorsFile::load(dir / "model.safetensors")) << v;
    EXPECT_FALSE(
        json::parse(olivia::test::read_file(dir / "card.json"), nullptr, false).is_discarded())
        << v;
  }
  auto [status, plan] = post_json(d, "/v1/plan", olivia::test::plan_body(4242, false).dump());
  EXPECT_EQ(status, 200) << plan.dump();
  const auto served_by = plan.value("model_version", "");
  if (served_by != serving) {
    // A job the restart re-queued may have activated its version since the listing:
    // then the plan comes from the version served now, registered and complete.
    const auto now = get_json(d, "/v1/models");
    EXPECT_EQ(served_by, now.value("serving", "")) << "the plan came from neither " << serving
                                                   << " nor the version served now";
    std::error_code ec;
    store::Connection c(db_file(data), true);
    auto st = c.prepare("SELECT dir FROM models WHERE version = ?");
    st.bind(1, served_by);
    ASSERT_TRUE(st.step()) << served_by << " is not registered";
    fs::path p = st.col_text(0);
    if (!p.is_absolute()) p = data / p;
    EXPECT_TRUE(fs::is_regular_file(p / "model.safetensors", ec)) << served_by;
  }
}

// The checks of every trial: the files as the kill left them, then the restarted daemon.
// Returns the new daemon (ready), or null when it did not become ready.
std::unique_ptr<Daemon> restart_and_check(std::unique_ptr<Daemon>& dead, const fs::path& data,
                                          const std::vector<std::string>& flags,
                                          const Captions& acked) {
  EXPECT_EQ(dead->kill(), -SIGKILL);
  EXPECT_EQ(integrity_check(data), "ok");
  expect_captions_stored(data, acked);
  const std::string old_log = dead->log();
  dead.reset();
  auto d = std::make_unique<Daemon>(data, flags);
  const auto ready = d->wait_ready();
  if (ready.value("status", "") != "ready") {
    ADD_FAILURE() << "the restarted daemon never became ready; previous run's log:\n"
                  << tail(old_log);
    return nullptr;
  }
  expect_jobs_recovered(data, d->pid());
  expect_versions_complete(*d, data, ready["model_version"].get<std::string>());
  expect_captions_stored(data, acked);
  return d;
}

std::vector<std::string> with(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

// Uploads n distinct frames; returns their image ids.
std::vector<std::int64_t> upload_frames(const Daemon& d, int n, std::uint64_t seed0) {
  std::vector<std::int64_t> ids;
  for (int off = 0; off < n; off += 16) {
    json imgs = json::array();
    for (int i = off; i < std::min(n, off + 16); ++i)
      imgs.push_back(olivia::test::b64(olivia::test::synthetic_frame(seed0 + i)));
    auto [status, body] = post_json(d, "/v1/images", json{{"images", imgs}}.dump());
    EXPECT_EQ(status, 201) << body.dump();
    for (const auto& img : body["images"]) ids.push_back(img["id"].get<std::int64_t>());
  }
  return ids;
}

// Imports one accepted caption for each image; records the acknowledged ones.
void caption_images(const Daemon& d, const std::vector<std::int64_t>& ids, const std::string& tag,
                    Captions& acked) {
  std::string jsonl;
  std::vector<std::pair<std::string, std::string>> texts;
  for (std::size_t i = 0; i < ids.size(); ++i) {
    texts.emplace_back(tag + " frame " + std::to_string(ids[i]) + ": people ahead on the " +
                           (i % 2 ? "left" : "right"),
                       i % 2 ? "keep right" : "slow down");
    jsonl += json{{"image_id", ids[i]},
                  {"long", texts.back().first},
                  {"short", texts.back().second},
                  {"source", "operator:crash"}}
                 .dump() +
             "\n";
  }
  auto [status, body] = post_json(d, "/v1/captions:import", jsonl, "application/x-ndjson");
  ASSERT_EQ(status, 201) << body.dump();
  for (std::size_t i = 0; i < body["results"].size(); ++i) {
    ASSERT_TRUE(body["results"][i]["ok"].get<bool>()) << body.dump();
    acked[body["results"][i]["caption_id"].get<std::int64_t>()] = texts[i];
  }
}

std::unique_ptr<Daemon> first_start(const fs::path& data, const fs::path& model_dir,
                                    const std::vector<std::string>& flags) {
  auto d = std::make_unique<Daemon>(data, with({"--model", model_dir.string()}, flags));
  if (d->wait_ready().value("status", "") != "ready") {
    d->kill();
    ADD_FAILURE() << "the daemon never became ready:\n" << tail(d->log());
    return nullptr;
  }
  return d;
}

fs::path lite_model(const olivia::test::TempDir& dir) {
  return olivia::test::write_lite_model(
      dir / "v0001", 7,
      {"an empty corridor, go straight", "two people approach, keep right",
       "a group stands ahead, pass on the left", "a door opens, stop and wait"});
}

// ---- (a) kills during caption imports ----------------------------------------------------

TEST(CrashSafety, KillDuringCaptionImport) {
  ::signal(SIGPIPE, SIG_IGN);
  const auto seed = crash_seed();
  std::mt19937 rng(seed);
  std::cout << "[ crash    ] caption import: seed " << seed << " (OLIVIA_CRASH_SEED to change)"
            << std::endl;
  constexpr int kTrials = 10;
  olivia::test::TempDir models, tmp;
  const fs::path data = tmp / "var";
  const std::vector<std::string> flags = {"--llu-batch", "100000"};  // no llu_update in this phase
  auto d = first_start(data, lite_model(models), flags);
  ASSERT_TRUE(d);
  const auto ids = upload_frames(*d, 24, 1000);
  ASSERT_EQ(ids.size(), 24u);

  Captions acked;
  int in_flight_kills = 0;
  for (int t = 0; t < kTrials; ++t) {
    std::mutex mu;
    Captions got;
    std::atomic<bool> stop{false}, in_flight{false};
    std::atomic<int> requests{0};
    // The operator: JSONL imports and per-image captions, back to back, until the daemon dies.
    std::thread op([&] {
      auto c = d->client();
      for (int k = 0; !stop; ++k) {
        const std::string tag = "trial " + std::to_string(t) + " request " + std::to_string(k);
        Captions mine;
        in_flight = true;
        if (k % 2 == 0) {
          std::string jsonl;
          std::vector<std::pair<std::string, std::string>> texts;
          for (int j = 0; j < 4; ++j) {
            texts.emplace_back(
                tag + " line " + std::to_string(j) + ": a person crosses, the robot should yield",
                "yield " + std::to_string(j));
            jsonl +=
                json{{"image_id", ids[static_cast<std::size_t>(t * 7 + k * 3 + j) % ids.size()]},
                     {"long", texts.back().first},
                     {"short", texts.back().second},
                     {"source", "operator:crash"}}
                    .dump() +
                "\n";
          }
          auto r = c.Post("/v1/captions:import", jsonl, "application/x-ndjson");
          in_flight = false;
          if (!r) break;
          if (r->status / 100 != 2) continue;
          auto body = json::parse(r->body);
          for (std::size_t j = 0; j < body["results"].size(); ++j) {
            if (body["results"][j].value("ok", false))
              mine[body["results"][j]["caption_id"].get<std::int64_t>()] = texts[j];
          }
        } else {
          const auto id = ids[static_cast<std::size_t>(t * 5 + k) % ids.size()];
          const std::pair<std::string, std::string> text{
              tag + ": a group stands by the door, pass on the left", "pass left"};
          auto r = c.Post(
              ("/v1/images/" + std::to_string(id) + "/captions").c_str(),
              json{{"long", text.first}, {"short", text.second}, {"source", "operator:crash"}}
                  .dump(),
              "application/json");
          in_flight = false;
          if (!r) break;
          if (r->status / 100 != 2) continue;
          mine[json::parse(r->body)["id"].get<std::int64_t>()] = text;
        }
        ++requests;
        std::lock_guard lock(mu);
        got.insert(mine.begin(), mine.end());
      }
    });
    const milliseconds delay(std::uniform_int_distribution<int>(0, 900)(rng));
    std::this_thread::sleep_for(delay);  // the random moment of the kill
    const bool hit = in_flight;
    d->kill();
    stop = true;
    op.join();
    in_flight_kills += hit;
    acked.insert(got.begin(), got.end());
    std::cout << "[ crash    ] (a) trial " << t << ": SIGKILL after " << delay.count() << " ms, "
              << requests.load() << " requests acknowledged (" << got.size()
              << " captions), request in flight: " << (hit ? "yes" : "no") << std::endl;
    d = restart_and_check(d, data, flags, acked);
    ASSERT_TRUE(d) << "trial " << t;
    ASSERT_FALSE(HasFailure()) << "trial " << t << " (seed " << seed << ")";
  }
  EXPECT_GT(acked.size(), 0u);
  EXPECT_GE(in_flight_kills, kTrials / 2) << "most kills should land inside a request";
  // The restarted daemon serves them too (pages of its list of operator captions).
  std::map<std::int64_t, std::string> listed;
  std::string cursor;
  for (int page = 0; page < 100; ++page) {
    auto j = get_json(*d, "/v1/captions?source=operator:crash&limit=500" +
                              (cursor.empty() ? "" : "&cursor=" + cursor));
    for (const auto& cap : j["captions"])
      listed[cap["id"].get<std::int64_t>()] = cap["long"].get<std::string>();
    if (!j["next_cursor"].is_string()) break;
    cursor = j["next_cursor"].get<std::string>();
  }
  for (const auto& [id, text] : acked) EXPECT_EQ(listed[id], text.first) << "caption " << id;
}

// ---- (b) kills while an llu_update runs ---------------------------------------------------

// The llu_update job queued or running, queuing one if none is (captioning the next
// fresh images when fewer than a batch wait); returns its id.
std::int64_t ensure_llu_job(const Daemon& d, const std::vector<std::int64_t>& pool,
                            std::size_t& next, int batch, Captions& acked) {
  auto pending = [&]() -> std::optional<std::int64_t> {
    const auto jobs = get_json(d, "/v1/jobs?kind=llu_update&limit=1000")["jobs"];
    for (const auto& j : jobs) {
      if (j["state"] == "queued" || j["state"] == "running") return j["id"].get<std::int64_t>();
    }
    return std::nullopt;
  };
  if (auto id = pending()) return *id;
  const auto captioned = get_json(d, "/v1/images?status=captioned&limit=1000")["images"].size();
  if (captioned < static_cast<std::size_t>(batch)) {
    std::vector<std::int64_t> fresh;
    for (int i = 0; i < batch && next < pool.size(); ++i) fresh.push_back(pool[next++]);
    EXPECT_EQ(fresh.size(), static_cast<std::size_t>(batch)) << "the image pool is used up";
    caption_images(d, fresh, "batch " + std::to_string(next),
                   acked);  // queues llu_update by itself
  } else {
    post_json(d, "/v1/jobs", json{{"kind", "llu_update"}}.dump());
  }
  auto id = pending();
  EXPECT_TRUE(id) << "no llu_update job was queued: "
                  << get_json(d, "/v1/jobs?kind=llu_update&limit=1000").dump();
  return id.value_or(0);
}

// Polls the store until job `id` satisfies pred (or the deadline); returns its last row.
template <typename Pred>
JobRow wait_job(const fs::path& data, std::int64_t id, Pred pred, seconds limit = seconds(120)) {
  store::Connection c(db_file(data), true);
  const auto deadline = Clock::now() + limit;
  JobRow row;
  while (Clock::now() < deadline) {
    auto rows = job_rows(c, "id = " + std::to_string(id));
    if (!rows.empty()) {
      row = rows[0];
      if (pred(row)) return row;
    }
    std::this_thread::sleep_for(milliseconds(2));
  }
  ADD_FAILURE() << "job " << id << " stayed " << row.state << " (progress " << row.progress << ")";
  return row;
}

// Waits until no llu_update job is queued or running.
void wait_llu_idle(const Daemon& d, const fs::path& data) {
  const auto jobs = get_json(d, "/v1/jobs?kind=llu_update&limit=1000")["jobs"];
  for (const auto& j : jobs) {
    if (j["state"] == "queued" || j["state"] == "running") {
      wait_job(data, j["id"].get<std::int64_t>(),
               [](const JobRow& r) { return r.state != "queued" && r.state != "running"; });
    }
  }
}

bool running_at_kill(const fs::path& data, std::int64_t id) {
  store::Connection c(db_file(data), true);
  auto rows = job_rows(c, "id = " + std::to_string(id));
  return !rows.empty() && rows[0].state == "running";
}

TEST(CrashSafety, KillWhileLluUpdateRuns) {
  ::signal(SIGPIPE, SIG_IGN);
  const auto seed = crash_seed() + 1;
  std::mt19937 rng(seed);
  std::cout << "[ crash    ] llu_update running: seed " << seed << std::endl;
  constexpr int kTrials = 8, kBatch = 4;
  olivia::test::TempDir models, tmp;
  const fs::path data = tmp / "var";
  // A small |B| and enough steps that the job runs for a few seconds, longer than the
  // latest kill (1.5 s), on a fast machine too (40 steps took 1.1 s on a 2026 EPYC core).
  const std::vector<std::string> flags = {
      "--llu-batch", std::to_string(kBatch), "--llu-steps", "120", "--llu-lr",
      "3e-4",        "--llu-dedup",          "1.0"};
  auto d = first_start(data, lite_model(models), flags);
  ASSERT_TRUE(d);
  const auto pool = upload_frames(*d, 32, 2000);
  std::size_t next = 0;
  Captions acked;
  int hits = 0;
  for (int t = 0; t < kTrials; ++t) {
    const auto job = ensure_llu_job(*d, pool, next, kBatch, acked);
    ASSERT_GT(job, 0);
    const std::string mine = "oliviad:" + std::to_string(d->pid()) + ":";
    const auto row = wait_job(data, job, [&](const JobRow& j) {
      return j.state == "running" && j.owner.rfind(mine, 0) == 0;
    });
    ASSERT_EQ(row.state, "running");
    const milliseconds delay(std::uniform_int_distribution<int>(0, 1500)(rng));
    std::this_thread::sleep_for(delay);  // the random moment of the kill
    d->kill();
    const bool hit = running_at_kill(data, job);
    hits += hit;
    std::cout << "[ crash    ] (b) trial " << t << ": SIGKILL " << delay.count() << " ms into job "
              << job << " (attempt " << row.attempts
              << "), running at the kill: " << (hit ? "yes" : "no") << std::endl;
    d = restart_and_check(d, data, flags, acked);
    ASSERT_TRUE(d) << "trial " << t;
    if (hit) {
      // Requeued (and maybe claimed again by the new daemon) or failed after its last attempt.
      store::Connection c(db_file(data), true);
      const auto after = job_rows(c, "id = " + std::to_string(job)).at(0);
      EXPECT_TRUE(after.state != "running" || after.attempts > row.attempts)
          << after.state << " " << after.owner;
      if (after.state == "failed") {
        EXPECT_NE(after.error.find("interrupted"), std::string::npos) << after.error;
      }
    }
    ASSERT_FALSE(HasFailure()) << "trial " << t << " (seed " << seed << ")";
  }
  EXPECT_GE(hits, kTrials - 1) << "the kills should land while the job runs";
}

// ---- (c) kills during an activation or an llu_update's version write ----------------------

TEST(CrashSafety, KillDuringActivationOrVersionWrite) {
  ::signal(SIGPIPE, SIG_IGN);
  const auto seed = crash_seed() + 2;
  std::mt19937 rng(seed);
  std::cout << "[ crash    ] activation / version write: seed " << seed << std::endl;
  constexpr int kTrials = 10, kBatch = 4;
  olivia::test::TempDir models, tmp;
  const fs::path data = tmp / "var";
  // Quick updates that pass the gate (the probe set of a random model is noise). No E_I
  // anchor: three steps at 30x the default step size on random weights, where the
  // anchor's pull can cost the batch its top-1 and the gate then (rightly) refuses; this
  // test is about kills, not about what an update is worth.
  const std::vector<std::string> flags = {
      "--llu-batch", std::to_string(kBatch), "--llu-steps", "3", "--llu-lr", "3e-4", "--llu-dedup",
      "1.0",         "--llu-probe-drop",     "1.0", "--llu-anchor", "0"};
  auto d = first_start(data, lite_model(models), flags);
  ASSERT_TRUE(d);
  const auto pool = upload_frames(*d, 64, 3000);
  std::size_t next = 0;
  Captions acked;
  std::set<std::int64_t> jobs_seen;
  // A second version to switch between.
  {
    const auto job = ensure_llu_job(*d, pool, next, kBatch, acked);
    jobs_seen.insert(job);
    const auto done = wait_job(
        data, job, [](const JobRow& j) { return j.state != "queued" && j.state != "running"; });
    ASSERT_EQ(done.state, "succeeded") << done.error;
  }
  int activation_trials = 0, write_trials = 0;
  for (int t = 0; t < kTrials; ++t) {
    std::string note;
    std::optional<std::string> acknowledged;  // an activation answered 200 before the kill
    std::set<std::string> may_serve;  // after an unacknowledged one: the old or the new version
    if (t % 2 == 0) {
      wait_llu_idle(*d, data);  // no update may activate its version meanwhile
      const auto listing = get_json(*d, "/v1/models");
      std::string target;
      for (const auto& m : listing["models"]) {
        if (m["version"] != listing["serving"]) target = m["version"].get<std::string>();
      }
      ASSERT_FALSE(target.empty()) << listing.dump();
      may_serve = {listing["serving"].get<std::string>(), target};
      std::mutex mu;
      std::thread op([&] {
        auto [status, body] = post_json(*d, "/v1/models/" + target + "/activate", "");
        std::lock_guard lock(mu);
        if (status == 200) acknowledged = body["version"].get<std::string>();
      });
      const milliseconds delay(std::uniform_int_distribution<int>(0, 400)(rng));
      std::this_thread::sleep_for(delay);  // the random moment of the kill
      d->kill();
      op.join();
      ++activation_trials;
      note = "activate " + target + ", SIGKILL after " + std::to_string(delay.count()) +
             " ms, acknowledged: " + (acknowledged ? "yes" : "no");
    } else {
      const auto job = ensure_llu_job(*d, pool, next, kBatch, acked);
      ASSERT_GT(job, 0);
      jobs_seen.insert(job);
      // Training is done at progress 0.82; the version is written, registered, D_T rebuilt,
      // activated.
      const auto row = wait_job(data, job, [](const JobRow& j) {
        return j.progress >= 0.82 || (j.state != "running" && j.state != "queued");
      });
      const milliseconds delay(std::uniform_int_distribution<int>(0, 250)(rng));
      std::this_thread::sleep_for(delay);
      d->kill();
      ++write_trials;
      store::Connection c(db_file(data), true);
      const auto at_kill = job_rows(c, "id = " + std::to_string(job)).at(0);
      auto st = c.prepare(
          "SELECT COUNT(*), IFNULL((SELECT version FROM models WHERE active = 1), '') FROM models");
      st.step();
      note = "job " + std::to_string(job) + " past training (progress " +
             std::to_string(row.progress) + "), SIGKILL after " + std::to_string(delay.count()) +
             " ms; at the kill: job " + at_kill.state + ", " + std::to_string(st.col_int(0)) +
             " versions registered, " + st.col_text(1) + " active";
    }
    std::cout << "[ crash    ] (c) trial " << t << ": " << note << std::endl;
    d = restart_and_check(d, data, flags, acked);
    ASSERT_TRUE(d) << "trial " << t;
    const auto now_serving = get_json(*d, "/readyz").value("model_version", "");
    if (acknowledged) {
      EXPECT_EQ(now_serving, *acknowledged) << "an acknowledged activation is lost";
    } else if (!may_serve.empty()) {
      EXPECT_TRUE(may_serve.count(now_serving)) << now_serving;
    }
    ASSERT_FALSE(HasFailure()) << "trial " << t << " (seed " << seed << ")";
  }

  // The worst moments, laid out by hand: the next version's directory renamed into
  // place but never registered, and a half-written temporary directory beside it.
  // Any job the trials left queued finishes first: it would take the next version.
  wait_llu_idle(*d, data);
  std::string next_version;
  {
    store::Connection c(db_file(data), true);
    auto st = c.prepare("SELECT version FROM models ORDER BY version DESC LIMIT 1");
    ASSERT_TRUE(st.step());
    const int n = std::stoi(st.col_text(0).substr(1));
    char buf[16];
    std::snprintf(buf, sizeof buf, "v%04d", n + 1);
    next_version = buf;
  }
  const auto serving = get_json(*d, "/readyz")["model_version"].get<std::string>();
  d->kill();
  const fs::path mdir = data / "models";
  fs::create_directories(mdir);
  fs::copy(serving == "v0001" ? models / "v0001" : mdir / serving, mdir / next_version,
           fs::copy_options::recursive);
  fs::create_directories(mdir / (".tmp-" + next_version + "-1"));
  olivia::test::write_file(mdir / (".tmp-" + next_version + "-1") / "model.safetensors", "trunc");
  d = restart_and_check(d, data, flags, acked);
  ASSERT_TRUE(d);
  const auto job = ensure_llu_job(*d, pool, next, kBatch, acked);
  jobs_seen.insert(job);
  const auto done = wait_job(
      data, job, [](const JobRow& j) { return j.state != "queued" && j.state != "running"; });
  EXPECT_EQ(done.state, "succeeded")
      << "an interrupted version write blocks later updates: " << done.error;
  if (done.state == "succeeded") {
    EXPECT_EQ(get_json(*d, "/readyz")["model_version"], next_version);
    const auto card = json::parse(olivia::test::read_file(mdir / next_version / "card.json"));
    EXPECT_EQ(card["version"], next_version);
    EXPECT_EQ(card["created_by"], "llu_update job " + std::to_string(job));
    EXPECT_FALSE(fs::exists(mdir / (".tmp-" + next_version + "-1")))
        << "the half-written directory is left";
  }
  expect_versions_complete(*d, data, get_json(*d, "/readyz")["model_version"].get<std::string>());

  // No update ever failed because of what an earlier kill left on disk.
  store::Connection c(db_file(data), true);
  for (const auto& j : job_rows(c, "kind = 'llu_update'")) {
    EXPECT_EQ(j.error.find("exists"), std::string::npos) << "job " << j.id << ": " << j.error;
  }
  EXPECT_EQ(activation_trials + write_trials, kTrials);
}

}  // namespace
}  // namespace olivia::server
