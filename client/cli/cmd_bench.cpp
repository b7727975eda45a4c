// `olivia bench encoders`: inference speed of the SC-CLIP encoders.
#include <time.h>

#include <chrono>
#include <memory>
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

struct BenchArgs {
  std::string model_dir, config;
  int batch = 1, iters = 10, threads = 1, text_len = 77, warmup = 2;
};

int run_encoders(const BenchArgs& a) {
  const std::string& model_dir = a.model_dir;
  const std::string& config = a.config;
  const int batch = a.batch, iters = a.iters, threads = a.threads, text_len = a.text_len, warmup = a.warmup;
  om::set_num_threads(threads);
  const auto model = model_dir.empty() ? om::ClipModel::random(om::ClipConfig::preset(config), 1)
                                       : om::ClipModel::load(model_dir);
  const auto& c = model->config();
  if (text_len > c.context_length)
    usage_error("--text-len " + std::to_string(text_len) + " exceeds the context length " +
                std::to_string(c.context_length));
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

void setup(CLI::App& root) {
  auto a = std::make_shared<BenchArgs>();
  CLI::App* bench = root.add_subcommand("bench", "benchmarks: olivia bench encoders ...");
  bench->require_subcommand(1);
  CLI::App* enc = bench->add_subcommand("encoders", "inference speed of the SC-CLIP encoders (SCIE, SCTE)");
  enc->footer(
      "Times the image encoder (SCIE) and the text encoder (SCTE) on random inputs after the warm-up\n"
      "runs and prints JSON {\"image_ms_per_item\": x, \"text_ms_per_item\": y, ...} (wall-clock per\n"
      "item; *_cpu_ms_per_item is process CPU time, all threads). Give --model or --config.");
  auto* model = enc->add_option("--model", a->model_dir, "a model directory (model.safetensors)")
                    ->check(existing_dir())
                    ->type_name("DIR");
  auto* config = enc->add_option("--config", a->config, "random weights of a preset instead")
                     ->check(CLI::IsMember({"lite", "vitb16"}))
                     ->type_name("NAME");
  model->excludes(config);
  enc->add_option("--batch", a->batch, "items per call")->check(CLI::Range(1, 1 << 20))->type_name("N");
  enc->add_option("--iters", a->iters, "timed calls")->check(CLI::Range(1, 1 << 20))->type_name("M");
  enc->add_option("--threads", a->threads, "threads for the matrix products")
      ->check(CLI::Range(1, 1024))
      ->type_name("T");
  enc->add_option("--text-len", a->text_len, "tokens per caption, start and end included")
      ->check(CLI::Range(2, 1 << 20))
      ->type_name("L");
  enc->add_option("--warmup", a->warmup, "untimed calls first")->check(CLI::Range(0, 1 << 20))->type_name("W");
  on_run(enc, [a] {
    if (a->model_dir.empty() == a->config.empty()) usage_error("give exactly one of --model or --config");
    return run_encoders(*a);
  });
}

}  // namespace

OLIVIA_CLI_COMMAND("bench", setup);

}  // namespace olivia::cli
