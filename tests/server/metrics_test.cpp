// /metrics (issue 17, item 6): values in full precision, the exposition format as
// Prometheus parses it (one TYPE per family, counters ending in _total, cumulative
// buckets), the standard process_* series read from /proc, and olivia_plans_in_flight.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <limits>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include "olivia/server/metrics.hpp"
#include "olivia/server/process_stats.hpp"
#include "server_fixture.hpp"

namespace olivia::server {
namespace {

using olivia::test::ServerFixture;

// One sample line of the text format: name{labels} value.
struct Sample {
  std::string name;
  std::map<std::string, std::string> labels;
  std::string value_text;
  double value = 0;
};

struct Exposition {
  std::map<std::string, std::string> types;  // family -> counter, gauge, histogram
  std::vector<Sample> samples;
  std::vector<std::string> problems;

  const Sample* find(const std::string& name, const std::map<std::string, std::string>& labels = {}) const {
    for (const auto& s : samples) {
      if (s.name != name) continue;
      bool match = true;
      for (const auto& [k, v] : labels) match = match && s.labels.count(k) && s.labels.at(k) == v;
      if (match) return &s;
    }
    return nullptr;
  }
};

bool is_name(const std::string& n) {
  if (n.empty() || std::isdigit(static_cast<unsigned char>(n[0]))) return false;
  for (unsigned char c : n) {
    if (!(std::isalnum(c) || c == '_' || c == ':')) return false;
  }
  return true;
}

// The family a sample belongs to: a histogram's _bucket, _sum and _count series are its own.
std::string family_of(const std::string& name, const std::map<std::string, std::string>& types) {
  for (const char* suffix : {"_bucket", "_sum", "_count"}) {
    const std::string s = suffix;
    if (name.size() > s.size() && name.compare(name.size() - s.size(), s.size(), s) == 0) {
      const auto base = name.substr(0, name.size() - s.size());
      if (auto it = types.find(base); it != types.end() && it->second == "histogram") return base;
    }
  }
  return name;
}

// Parses the text exposition format (version 0.0.4) strictly, noting every departure.
Exposition parse_exposition(const std::string& text) {
  Exposition e;
  std::istringstream in(text);
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    const std::string where = "line " + std::to_string(n) + " '" + line + "': ";
    if (line.empty()) continue;
    if (line.rfind("# TYPE ", 0) == 0) {
      std::istringstream t(line.substr(7));
      std::string name, type;
      t >> name >> type;
      if (!is_name(name)) e.problems.push_back(where + "bad family name");
      if (type != "counter" && type != "gauge" && type != "histogram") e.problems.push_back(where + "bad type");
      if (e.types.count(name)) e.problems.push_back(where + "second TYPE for the family");
      for (const auto& s : e.samples) {
        if (family_of(s.name, {{name, type}}) == name) e.problems.push_back(where + "TYPE after its samples");
      }
      e.types[name] = type;
      continue;
    }
    if (line[0] == '#') {
      if (line.rfind("# HELP ", 0) != 0) e.problems.push_back(where + "unknown comment");
      continue;
    }
    Sample s;
    std::size_t i = 0;
    while (i < line.size() && line[i] != '{' && line[i] != ' ') ++i;
    s.name = line.substr(0, i);
    if (!is_name(s.name)) e.problems.push_back(where + "bad metric name");
    if (i < line.size() && line[i] == '{') {
      ++i;
      while (i < line.size() && line[i] != '}') {
        const auto eq = line.find('=', i);
        if (eq == std::string::npos || eq + 1 >= line.size() || line[eq + 1] != '"') {
          e.problems.push_back(where + "bad label");
          break;
        }
        const std::string key = line.substr(i, eq - i);
        std::string value;
        std::size_t j = eq + 2;
        for (; j < line.size() && line[j] != '"'; ++j) {
          if (line[j] == '\\' && j + 1 < line.size()) ++j;
          value.push_back(line[j]);
        }
        if (!is_name(key) || s.labels.count(key)) e.problems.push_back(where + "bad or repeated label name");
        s.labels[key] = value;
        i = j + 1;
        if (i < line.size() && line[i] == ',') ++i;
      }
      ++i;  // '}'
    }
    if (i >= line.size() || line[i] != ' ') {
      e.problems.push_back(where + "no value");
      continue;
    }
    s.value_text = line.substr(i + 1);
    char* end = nullptr;
    s.value = std::strtod(s.value_text.c_str(), &end);
    if (s.value_text.empty() || *end != '\0') e.problems.push_back(where + "value is not a number");
    const auto family = family_of(s.name, e.types);
    if (!e.types.count(family)) e.problems.push_back(where + "sample before (or without) its TYPE");
    e.samples.push_back(std::move(s));
  }
  for (const auto& [family, type] : e.types) {
    const bool total = family.size() > 6 && family.compare(family.size() - 6, 6, "_total") == 0;
    if (type == "counter" && !total) e.problems.push_back(family + ": a counter whose name does not end in _total");
    if (type != "counter" && total) e.problems.push_back(family + ": a " + type + " named _total");
  }
  return e;
}

// Histograms: every series' buckets are cumulative and its +Inf bucket equals _count.
void expect_histograms_consistent(const Exposition& e) {
  for (const auto& [family, type] : e.types) {
    if (type != "histogram") continue;
    std::map<std::string, std::vector<const Sample*>> buckets;  // by the labels other than le
    for (const auto& s : e.samples) {
      if (s.name != family + "_bucket") continue;
      std::string key;
      for (const auto& [k, v] : s.labels) key += k == "le" ? "" : k + "=" + v + ",";
      buckets[key].push_back(&s);
    }
    for (const auto& [key, bs] : buckets) {
      for (std::size_t i = 1; i < bs.size(); ++i) {
        EXPECT_LE(bs[i - 1]->value, bs[i]->value) << family << " " << key;
        EXPECT_LT(std::strtod(bs[i - 1]->labels.at("le").c_str(), nullptr),
                  std::strtod(bs[i]->labels.at("le").c_str(), nullptr));
      }
      ASSERT_FALSE(bs.empty());
      EXPECT_EQ(bs.back()->labels.at("le"), "+Inf") << family << " " << key;
      for (const auto& s : e.samples) {
        std::string skey;
        for (const auto& [k, v] : s.labels) skey += k + "=" + v + ",";
        if (s.name == family + "_count" && skey == key) {
          EXPECT_EQ(s.value, bs.back()->value) << family << " " << key;
        }
      }
    }
  }
}

TEST(Metrics, NumbersArePrintedInFullPrecision) {
  EXPECT_EQ(prometheus_number(0.1 + 0.2), "0.30000000000000004");
  EXPECT_EQ(prometheus_number(1234.5678901234567), "1234.5678901234567");
  EXPECT_EQ(prometheus_number(86400.123456789), "86400.123456789");
  EXPECT_EQ(prometheus_number(0.0005), "0.0005");
  EXPECT_EQ(prometheus_number(3.0), "3");
  EXPECT_EQ(prometheus_number(-2.0), "-2");
  EXPECT_EQ(prometheus_number(0.0), "0");
  EXPECT_EQ(prometheus_number(1e15), "1000000000000000");  // an integer past 6 digits stays exact
  EXPECT_EQ(prometheus_number(36028797018963968.0), "36028797018963968");  // past 2^53: still every digit
  EXPECT_EQ(prometheus_number(1.5e-7), "0.00000015");
  EXPECT_EQ(prometheus_number(2.5e-12), "2.5e-12");
  EXPECT_EQ(prometheus_number(6.02214076e23), "6.02214076e+23");
  EXPECT_EQ(prometheus_number(std::numeric_limits<double>::infinity()), "+Inf");
  EXPECT_EQ(prometheus_number(-std::numeric_limits<double>::infinity()), "-Inf");
  EXPECT_EQ(prometheus_number(std::nan("")), "NaN");
  // Every double reads back exactly.
  for (double v : {1.0 / 3.0, 2.0 / 3.0 * 1e-9, 6.02214076e23, 5e-324, 1.7976931348623157e308, -123.456}) {
    EXPECT_EQ(std::strtod(prometheus_number(v).c_str(), nullptr), v) << prometheus_number(v);
  }
}

TEST(Metrics, HistogramSumsKeepEveryDigit) {
  Metrics m;
  // A day at 450 plans/s: 38.9 M observations of ~5 ms; the sum must still resolve one.
  m.observe_stage("total", 194400000.0);
  m.observe_stage("total", 1.25);
  m.add_counter("olivia_things_total", "Things.", [] {
    return std::vector<std::pair<std::string, double>>{{"kind=\"a\"", 12345678.0}};
  });
  const auto e = parse_exposition(m.render());
  EXPECT_TRUE(e.problems.empty()) << ::testing::PrintToString(e.problems);
  const auto* sum = e.find("olivia_plan_stage_duration_seconds_sum", {{"stage", "total"}});
  ASSERT_TRUE(sum);
  EXPECT_EQ(sum->value, (194400000.0 + 1.25) / 1000.0) << sum->value_text;
  EXPECT_EQ(sum->value_text, "194400.00125");
  EXPECT_EQ(e.types.at("olivia_things_total"), "counter");
  ASSERT_TRUE(e.find("olivia_things_total"));
  EXPECT_EQ(e.find("olivia_things_total")->value_text, "12345678");
  const auto* bucket = e.find("olivia_plan_stage_duration_seconds_bucket", {{"le", "0.0005"}});
  ASSERT_TRUE(bucket) << m.render();
}

TEST(Metrics, ProcStatLinesAreParsedWhateverTheProcessName) {
  // proc(5): utime 14, stime 15, starttime 22, vsize 23, rss 24; the name holds ") (".
  const std::string line =
      "4242 (oliviad) (x y)) S 1 4242 4242 0 -1 4194560 1234 0 0 0 250 50 0 0 20 0 9 0 360000 1048576000 "
      "25600 18446744073709551615 1 1 0 0 0 0 0 4096 0 0 0 0 17 1 0 0 0 0 0";
  ProcessStats s;
  ASSERT_TRUE(parse_proc_stat(line, 100, 4096, 1.7e9, s));
  EXPECT_DOUBLE_EQ(s.cpu_seconds, 3.0);
  EXPECT_DOUBLE_EQ(s.start_time_seconds, 1.7e9 + 3600);
  EXPECT_DOUBLE_EQ(s.virtual_bytes, 1048576000.0);
  EXPECT_DOUBLE_EQ(s.resident_bytes, 25600.0 * 4096);
  EXPECT_FALSE(parse_proc_stat("garbage", 100, 4096, 0, s));
  EXPECT_FALSE(parse_proc_stat("1 (x) S 1 2 3", 100, 4096, 0, s));
  EXPECT_EQ(parse_boot_time("cpu  1 2 3\nintr 5\nbtime 1765000000\nprocesses 9\n"), 1765000000.0);
  EXPECT_FALSE(parse_boot_time("cpu 1 2 3\n").has_value());
}

TEST(Metrics, TheDaemonExportsProcessSeriesInTheExpositionFormat) {
  ServerFixture f;
  auto c = f.client();
  ASSERT_EQ(c.Get("/healthz")->status, 200);
  ASSERT_EQ(c.Get("/no-such-route")->status, 404);
  // One stage timing with more digits than the old 6-digit output kept.
  f.app().metrics().observe_stage("decode", 1.23456789012345);
  auto r = c.Get("/metrics");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200);
  const auto e = parse_exposition(r->body);
  EXPECT_TRUE(e.problems.empty()) << ::testing::PrintToString(e.problems) << "\n" << r->body;
  expect_histograms_consistent(e);

  const double now = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  for (const auto& [name, type] : std::map<std::string, std::string>{{"process_cpu_seconds_total", "counter"},
                                                                     {"process_resident_memory_bytes", "gauge"},
                                                                     {"process_virtual_memory_bytes", "gauge"},
                                                                     {"process_open_fds", "gauge"},
                                                                     {"process_max_fds", "gauge"},
                                                                     {"process_start_time_seconds", "gauge"},
                                                                     {"olivia_plans_in_flight", "gauge"},
                                                                     {"olivia_llu_frames_total", "counter"},
                                                                     {"olivia_http_requests_total", "counter"}}) {
    ASSERT_TRUE(e.types.count(name)) << name << " missing\n" << r->body;
    EXPECT_EQ(e.types.at(name), type) << name;
  }
  auto value = [&](const std::string& name, const std::map<std::string, std::string>& labels = {}) {
    const auto* s = e.find(name, labels);
    EXPECT_TRUE(s) << name << " has no sample";
    return s ? s->value : std::nan("");
  };
  EXPECT_GT(value("process_cpu_seconds_total"), 0.0);
  EXPECT_GT(value("process_resident_memory_bytes"), 1e6);  // this test process, the model loaded
  EXPECT_GE(value("process_virtual_memory_bytes"), value("process_resident_memory_bytes"));
  EXPECT_GE(value("process_open_fds"), 3.0);  // at least stdin, stdout, stderr and the listening socket
  if (e.find("process_max_fds")) {
    EXPECT_LE(value("process_open_fds"), value("process_max_fds"));
  }
  const double started = value("process_start_time_seconds");
  EXPECT_LE(started, now + 1);
  EXPECT_GT(started, now - 3600) << "this test process started within the hour";
  EXPECT_EQ(value("olivia_plans_in_flight"), 0.0);
  // Integers as integers, other values unrounded.
  const auto* healthz = e.find("olivia_http_requests_total", {{"route", "healthz"}, {"status", "200"}});
  ASSERT_TRUE(healthz);
  EXPECT_EQ(healthz->value_text, "1");
  const auto* decode = e.find("olivia_plan_stage_duration_seconds_sum", {{"stage", "decode"}});
  ASSERT_TRUE(decode);
  EXPECT_EQ(decode->value, 1.23456789012345 / 1000.0) << decode->value_text;
  EXPECT_EQ(decode->value_text, prometheus_number(1.23456789012345 / 1000.0));
  EXPECT_GE(decode->value_text.size(), 15u) << decode->value_text;
}

TEST(Metrics, PlansInFlightCountsRequestsOfThePlanRouteBeingHandled) {
  ServerFixture f(ServerConfig{}, /*load_model=*/false);
  // A stand-in for POST /v1/plan: the gauge counts requests by route name ("plan").
  std::mutex mu;
  std::condition_variable cv;
  int entered = 0;
  bool release = false;
  f.app().add_route({"GET", "/test/slow-plan", Role::kNone, "plan", [&](Request&) {
                       std::unique_lock lock(mu);
                       ++entered;
                       cv.notify_all();
                       cv.wait(lock, [&] { return release; });
                       return Response::json({{"ok", true}});
                     }});
  auto in_flight = [&] {
    auto r = f.client().Get("/metrics");
    const auto exposition = parse_exposition(r->body);  // find() points into it: keep it alive
    const auto* s = exposition.find("olivia_plans_in_flight");
    return s ? s->value : -1.0;
  };
  EXPECT_EQ(in_flight(), 0.0);
  std::vector<std::thread> clients;
  for (int i = 0; i < 2; ++i) clients.emplace_back([&] { EXPECT_EQ(f.client().Get("/test/slow-plan")->status, 200); });
  {
    std::unique_lock lock(mu);
    ASSERT_TRUE(cv.wait_for(lock, std::chrono::seconds(10), [&] { return entered == 2; }));
  }
  EXPECT_EQ(in_flight(), 2.0);
  {
    std::lock_guard lock(mu);
    release = true;
  }
  cv.notify_all();
  for (auto& t : clients) t.join();
  EXPECT_EQ(in_flight(), 0.0);
}

}  // namespace
}  // namespace olivia::server
