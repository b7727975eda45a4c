// Request counters and latency histograms per route, plus named gauges, rendered
// in the Prometheus text exposition format (version 0.0.4).
#pragma once

#include <array>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <vector>

namespace olivia::server {

class Metrics {
 public:
  // Bucket upper bounds in milliseconds (plus +Inf).
  static constexpr std::array<double, 13> kBucketsMs = {0.5, 1, 2, 5, 10, 20, 30, 50, 100, 250, 500, 1000, 5000};

  void observe_request(const std::string& route, const std::string& method, int status, double ms);
  // Per-stage plan timings (decode, image_encoder, retrieve, tpn, tsm, total).
  void observe_stage(const std::string& stage, double ms);
  // A gauge sampled at scrape time: name, help, and labelled values.
  using GaugeFn = std::function<std::vector<std::pair<std::string, double>>()>;
  void add_gauge(const std::string& name, const std::string& help, GaugeFn fn);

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
  struct Gauge {
    std::string name, help;
    GaugeFn fn;
  };
  std::vector<Gauge> gauges_;
};

}  // namespace olivia::server
