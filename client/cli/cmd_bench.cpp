// `olivia bench encoders`: inference speed of the SC-CLIP encoders.
#include <time.h>

#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "command.hpp"
#include "olivia/model/clip.hpp"
#include "olivia/model/error.hpp"

namespace olivia::cli {
namespace {

namespace om = olivia::model;

constexpr const char* kUsage =
    "usage: olivia bench encoders (--model DIR | --config lite|vitb16) [--batch N] [--iters M]\n"
    "                             [--threads T] [--text-len L] [--warmup W]\n"
    "\n"
    "Times the image encoder (SCIE) and the text encoder (SCTE) on random inputs after W\n"
    "warm-up runs (default 2) and prints JSON\n"
    "  {\"image_ms_per_item\": x, \"text_ms_per_item\": y, ...}\n"
    "(wall-clock per item; *_cpu_ms_per_item is process CPU time, all threads)\n"
    "  --model DIR       a model directory (model.safetensors)\n"
    "  --config NAME     random weights of a preset instead: lite or vitb16\n"
    "  --batch N         items per call (default 1)\n"
    "  --iters M         timed calls (default 10)\n"
    "  --threads T       threads for the matrix products (default 1)\n"
    "  --text-len L      tokens per caption, start and end included (default 77)";

[[noreturn]] void usage_error(const std::string& msg) {
  throw Error(ErrorKind::kInvalidArgument, msg + " (see olivia bench --help)");
}

int to_int(const std::string& s, const std::string& flag, int lo) {
  try {
    std::size_t used = 0;
    const int v = std::stoi(s, &used);
    if (used == s.size() && v >= lo) return v;
  } catch (const std::exception&) {
  }
  usage_error(flag + ": expected an integer >= " + std::to_string(lo) + ", got '" + s + "'");
}

double process_cpu_ms() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) * 1e-6;
}

struct Timing {
  double wall_ms = 0.0;  // per call
  double cpu_ms = 0.0;   // process CPU time per call (all threads)
};

template <typename F>
Timing time_calls(F&& f, int warmup, int iters) {
  for (int i = 0; i < warmup; ++i) f();
  const double c0 = process_cpu_ms();
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < iters; ++i) f();
  const auto t1 = std::chrono::steady_clock::now();
  Timing t;
  t.wall_ms = std::chrono::duration<double, std::milli>(t1 - t0).count() / iters;
  t.cpu_ms = (process_cpu_ms() - c0) / iters;
  return t;
}

int run_encoders(const std::vector<std::string>& args) {
  std::string model_dir, config;
  int batch = 1, iters = 10, threads = 1, text_len = 77, warmup = 2;
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    auto value = [&]() -> const std::string& {
      if (i + 1 >= args.size()) usage_error(a + " needs a value");
      return args[++i];
    };
    if (a == "--model") model_dir = value();
    else if (a == "--config") config = value();
    else if (a == "--batch") batch = to_int(value(), a, 1);
    else if (a == "--iters") iters = to_int(value(), a, 1);
    else if (a == "--threads") threads = to_int(value(), a, 1);
    else if (a == "--text-len") text_len = to_int(value(), a, 2);
    else if (a == "--warmup") warmup = to_int(value(), a, 0);
    else usage_error("unknown option '" + a + "'");
  }
  if (model_dir.empty() == config.empty()) usage_error("give exactly one of --model or --config");
  om::set_num_threads(threads);
  const auto model = model_dir.empty() ? om::ClipModel::random(om::ClipConfig::preset(config), 1)
                                       : om::ClipModel::load(model_dir);
  const auto& c = model->config();
  if (text_len > c.context_length) usage_error("--text-len exceeds the context length");
  std::mt19937 rng(7);
  std::normal_distribution<float> nd;
  std::vector<float> images(static_cast<std::size_t>(batch) * 3 * c.image_resolution * c.image_resolution);
  for (auto& v : images) v = nd(rng);
  std::uniform_int_distribution<int32_t> id(1, c.vocab_size - 3);
  std::vector<std::vector<int32_t>> tokens(batch);
  for (auto& row : tokens) {
    row.push_back(c.vocab_size - 2);
    for (int k = 0; k < text_len - 2; ++k) row.push_back(id(rng));
    row.push_back(c.vocab_size - 1);
  }
  const Timing img = time_calls([&] { (void)model->visual.encode(images, batch); }, warmup, iters);
  const Timing txt = time_calls([&] { (void)model->text.encode(tokens); }, warmup, iters);
  nlohmann::json out = {{"image_ms_per_item", img.wall_ms / batch},
                        {"text_ms_per_item", txt.wall_ms / batch},
                        {"image_cpu_ms_per_item", img.cpu_ms / batch},
                        {"text_cpu_ms_per_item", txt.cpu_ms / batch},
                        {"batch", batch}, {"iters", iters}, {"threads", threads},
                        {"text_len", text_len}, {"model", model_dir.empty() ? config : model_dir}};
  std::printf("%s\n", out.dump().c_str());
  return kExitOk;
}

int run_bench(const std::vector<std::string>& args) {
  if (args.empty() || args[0] != "encoders") usage_error("unknown or missing benchmark (encoders)");
  return run_encoders(std::vector<std::string>(args.begin() + 1, args.end()));
}

}  // namespace

OLIVIA_CLI_COMMAND("bench", "benchmarks: olivia bench encoders ...", kUsage, run_bench);

}  // namespace olivia::cli
