// Request counters and latency histograms per route, plus named gauges and counters
// sampled at scrape time, rendered in the Prometheus text exposition format (version
// 0.0.4). Names follow Prometheus' conventions: base units in the name (_seconds,
// _bytes), counters end in _total. Values are printed in full (prometheus_number).
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <tuple>
#include <vector>

namespace olivia::server {

// A sample value as the exposition format writes it: integers as integers, other
// finite numbers as the shortest decimal that reads back as the same double (no
// rounding to 6 digits), and +Inf, -Inf, NaN.
std::string prometheus_number(double v);

class Metrics {
 public:
  // Bucket upper bounds in milliseconds (plus +Inf).
  static constexpr std::array<double, 13> kBucketsMs = {0.5, 1, 2, 5, 10, 20, 30, 50, 100, 250, 500, 1000, 5000};

  void observe_request(const std::string& route, const std::string& method, int status, double ms);
  // Per-stage plan timings (decode, image_encoder, retrieve, tpn, tsm, total).
  void observe_stage(const std::string& stage, double ms);
  // A series sampled at scrape time: name, help, and labelled values ("" = no labels).
  using GaugeFn = std::function<std::vector<std::pair<std::string, double>>()>;
  void add_gauge(const std::string& name, const std::string& help, GaugeFn fn);
  // The same for a monotonic count kept elsewhere (the name ends in _total).
  void add_counter(const std::string& name, const std::string& help, GaugeFn fn);

  // Requests of a route being handled now: counted for the guard's lifetime.
  class InFlight {
   public:
    InFlight(Metrics& m, std::string route);
    ~InFlight();
    InFlight(const InFlight&) = delete;
    InFlight& operator=(const InFlight&) = delete;

   private:
    Metrics& m_;
    std::string route_;
  };
  int in_flight(const std::string& route) const;

  std::string render() const;

 private:
  struct Histogram {
    std::array<std::uint64_t, kBucketsMs.size() + 1> counts{};
    double sum = 0;
    std::uint64_t n = 0;
    void observe(double ms);
  };
  mutable std::mutex mu_;
  std::map<std::tuple<std::string, std::string, int>, std::uint64_t> requests_;
  std::map<std::string, Histogram> latency_;
  std::map<std::string, Histogram> stages_;
  std::map<std::string, int> in_flight_;
  struct Gauge {
    std::string name, help, type;  // type: gauge or counter
    GaugeFn fn;
  };
  std::vector<Gauge> gauges_;
};

}  // namespace olivia::server
