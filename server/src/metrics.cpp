#include "olivia/server/metrics.hpp"

#include <charconv>
#include <cmath>
#include <cstdlib>
#include <sstream>

namespace olivia::server {

std::string prometheus_number(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "+Inf" : "-Inf";
  char buf[64];
  // Integral values below 2^53 are exact as integers: "12", not "12.0" or "1.2e+01".
  if (std::abs(v) < 9007199254740992.0 && v == std::trunc(v)) {
    const auto [end, ec] = std::to_chars(buf, buf + sizeof buf, static_cast<std::int64_t>(v));
    return std::string(buf, end);
  }
  // The shortest digits that read back as the same double (at most 17), written out
  // (0.0005, not 5e-04) unless the exponent is far from 0.
  const auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
  std::string out(buf, end);
  if (const auto e = out.find('e'); e != std::string::npos) {
    const int exponent = std::atoi(out.c_str() + e + 1);
    if (exponent >= -9 && exponent <= 20) {
      const auto [fend, fec] = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::fixed);
      if (fec == std::errc()) out.assign(buf, fend);
    }
  }
  return out;
}

void Metrics::Histogram::observe(double ms) {
  std::size_t i = 0;
  while (i < kBucketsMs.size() && ms > kBucketsMs[i]) ++i;
  ++counts[i];
  sum += ms;
  ++n;
}

void Metrics::observe_request(const std::string& route, const std::string& method, int status,
                              double ms) {
  std::lock_guard lock(mu_);
  ++requests_[{route, method, status}];
  latency_[route].observe(ms);
}

void Metrics::observe_stage(const std::string& stage, double ms) {
  std::lock_guard lock(mu_);
  stages_[stage].observe(ms);
}

void Metrics::add_gauge(const std::string& name, const std::string& help, GaugeFn fn) {
  std::lock_guard lock(mu_);
  gauges_.push_back({name, help, "gauge", std::move(fn)});
}

void Metrics::add_counter(const std::string& name, const std::string& help, GaugeFn fn) {
  std::lock_guard lock(mu_);
  gauges_.push_back({name, help, "counter", std::move(fn)});
}

Metrics::InFlight::InFlight(Metrics& m, std::string route) : m_(m), route_(std::move(route)) {
  std::lock_guard lock(m_.mu_);
  ++m_.in_flight_[route_];
}

Metrics::InFlight::~InFlight() {
  std::lock_guard lock(m_.mu_);
  --m_.in_flight_[route_];
}

int Metrics::in_flight(const std::string& route) const {
  std::lock_guard lock(mu_);
  const auto it = in_flight_.find(route);
  return it == in_flight_.end() ? 0 : it->second;
}

namespace {
std::string escape_label(const std::string& v) {
  std::string out;
  for (char c : v) {
    if (c == '\\' || c == '"') out.push_back('\\');
    if (c == '\n') {
      out += "\\n";
      continue;
    }
    out.push_back(c);
  }
  return out;
}

void render_histogram(std::ostringstream& os, const std::string& name, const std::string& label,
                      const std::string& value, const std::array<std::uint64_t, 14>& counts,
                      double sum, std::uint64_t n) {
  std::uint64_t cumulative = 0;
  for (std::size_t i = 0; i < counts.size(); ++i) {
    cumulative += counts[i];
    os << name << "_bucket{" << label << "=\"" << escape_label(value) << "\",le=\"";
    if (i < Metrics::kBucketsMs.size()) {
      os << prometheus_number(Metrics::kBucketsMs[i] / 1000.0);
    } else {
      os << "+Inf";
    }
    os << "\"} " << cumulative << "\n";
  }
  os << name << "_sum{" << label << "=\"" << escape_label(value) << "\"} " << prometheus_number(sum / 1000.0) << "\n";
  os << name << "_count{" << label << "=\"" << escape_label(value) << "\"} " << n << "\n";
}
}  // namespace

std::string Metrics::render() const {
  std::vector<Gauge> gauges;
  std::ostringstream os;
  {
    std::lock_guard lock(mu_);
    os << "# HELP olivia_http_requests_total HTTP requests answered, by route, method and status.\n"
          "# TYPE olivia_http_requests_total counter\n";
    for (const auto& [key, n] : requests_) {
      const auto& [route, method, status] = key;
      os << "olivia_http_requests_total{route=\"" << escape_label(route) << "\",method=\""
         << method << "\",status=\"" << status << "\"} " << n << "\n";
    }
    os << "# HELP olivia_http_request_duration_seconds Request latency by route.\n"
          "# TYPE olivia_http_request_duration_seconds histogram\n";
    for (const auto& [route, h] : latency_) {
      render_histogram(os, "olivia_http_request_duration_seconds", "route", route, h.counts, h.sum, h.n);
    }
    os << "# HELP olivia_plan_stage_duration_seconds Plan pipeline stage latency.\n"
          "# TYPE olivia_plan_stage_duration_seconds histogram\n";
    for (const auto& [stage, h] : stages_) {
      render_histogram(os, "olivia_plan_stage_duration_seconds", "stage", stage, h.counts, h.sum, h.n);
    }
    gauges = gauges_;
  }
  // Gauges and counters kept elsewhere are sampled outside the lock: they may query the store.
  for (const auto& g : gauges) {
    os << "# HELP " << g.name << " " << g.help << "\n# TYPE " << g.name << " " << g.type << "\n";
    for (const auto& [labels, v] : g.fn()) {
      os << g.name << (labels.empty() ? "" : "{" + labels + "}") << " " << prometheus_number(v) << "\n";
    }
  }
  return os.str();
}

}  // namespace olivia::server
