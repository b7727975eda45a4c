// Fuzzes the daemon's request path below HTTP: App::handle() with fuzzed JSON bodies on
// the JSON POST routes of API.md (plan, retrieve, the embed routes, image upload,
// captions and the JSONL caption import). One App serves every input: a temporary data
// directory, a random lite SC-CLIP model loaded before the first input, loopback and no
// tokens, so every role check passes.
//
// Invariant: handle() never crashes and never answers 5xx. With the model loaded, a
// 503 would mean "out of memory" or a refused model, both bugs for these small inputs,
// so any status >= 500 aborts (after printing the answer).
//
// Input: byte 0 picks the route (low 3 bits) and the Content-Type (next 2 bits); the
// rest is the body.
//
// The project headers come first (httplib's <resolv.h> `_res` macro breaks Eigen); this
// file includes no httplib header at all.
#include "fuzz_util.hpp"
#include "olivia/model/clip.hpp"
#include "olivia/model/pipeline.hpp"
#include "olivia/server/app.hpp"
#include "olivia/server/config.hpp"
#include "olivia/server/http_types.hpp"

#include <unistd.h>

#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;
using olivia::fuzz::base64;
using olivia::server::App;
using olivia::server::Request;
using olivia::server::Response;

struct Target {
  const char* method;
  const char* path;
};
// Image 1 and caption 1 exist (created in setup), so the routes with an id reach their
// body parsing.
constexpr std::array<Target, 8> kTargets = {{
    {"POST", "/v1/plan"},
    {"POST", "/v1/retrieve"},
    {"POST", "/v1/embed/image"},
    {"POST", "/v1/embed/text"},
    {"POST", "/v1/images"},
    {"POST", "/v1/images/1/captions"},
    {"POST", "/v1/captions:import"},
    {"PATCH", "/v1/captions/1"},
}};
constexpr std::array<const char*, 4> kContentTypes = {"application/json", "", "text/plain",
                                                      "application/json; charset=utf-8"};

std::uint32_t crc32(const std::string& s) {
  std::uint32_t c = 0xffffffffu;
  for (unsigned char ch : s) {
    c ^= ch;
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xedb88320u & (0u - (c & 1u)));
  }
  return ~c;
}

void be32(std::string& out, std::uint32_t v) {
  for (int i = 3; i >= 0; --i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

void chunk(std::string& png, const char* type, const std::string& data) {
  be32(png, static_cast<std::uint32_t>(data.size()));
  const std::string td = std::string(type, 4) + data;
  png += td;
  be32(png, crc32(td));
}

// A small grey-gradient RGB PNG: one zlib "stored" block, no compression.
std::string tiny_png(int w, int h) {
  std::string raw;
  for (int y = 0; y < h; ++y) {
    raw.push_back('\0');
    for (int x = 0; x < w * 3; ++x) raw.push_back(static_cast<char>((x * 7 + y * 13) & 0xff));
  }
  std::string z = "\x78\x01";
  z.push_back('\x01');
  const auto n = static_cast<std::uint16_t>(raw.size());
  z.push_back(static_cast<char>(n & 0xff));
  z.push_back(static_cast<char>(n >> 8));
  z.push_back(static_cast<char>(~n & 0xff));
  z.push_back(static_cast<char>((~n >> 8) & 0xff));
  z += raw;
  std::uint32_t a = 1, b = 0;
  for (unsigned char ch : raw) {
    a = (a + ch) % 65521;
    b = (b + a) % 65521;
  }
  be32(z, (b << 16) | a);
  std::string png = "\x89PNG\r\n\x1a\n";
  std::string ihdr;
  be32(ihdr, static_cast<std::uint32_t>(w));
  be32(ihdr, static_cast<std::uint32_t>(h));
  ihdr += std::string("\x08\x02\x00\x00\x00", 5);
  chunk(png, "IHDR", ihdr);
  chunk(png, "IDAT", z);
  chunk(png, "IEND", "");
  return png;
}


Response call(App& app, const char* method, const char* path, std::string body, const char* content_type) {
  Request r;
  r.method = method;
  r.path = path;
  r.remote_addr = "127.0.0.1";
  if (*content_type) r.headers.emplace("content-type", content_type);
  r.body = std::move(body);
  return app.handle(r);
}

[[noreturn]] void setup_failed(const std::string& what, const Response& r) {
  std::fprintf(stderr, "request_fuzz: setup: %s -> %d %s\n", what.c_str(), r.status, r.body.c_str());
  std::abort();
}

fs::path g_dir;
App* g_app = nullptr;

void teardown() {
  delete g_app;
  g_app = nullptr;
  std::error_code ec;
  if (!g_dir.empty()) fs::remove_all(g_dir, ec);
}

App& app() {
  static App* const instance = [] {
    std::string tmpl = (fs::temp_directory_path() / "olivia-request-fuzz-XXXXXX").string();
    if (!::mkdtemp(tmpl.data())) {
      std::perror("request_fuzz: mkdtemp");
      std::abort();
    }
    g_dir = tmpl;
    // A complete model version with random lite weights, as the server tests write it
    // (tests/server/daemon_helpers.hpp): SC-CLIP, TPN and TSM, a byte-level tokenizer
    // (no merges) and a few seed captions.
    const fs::path model_dir = g_dir / "model";
    auto clip = olivia::model::ClipModel::random(olivia::model::ClipConfig::preset("lite"), 7);
    olivia::model::PipelineConfig pc;
    pc.tpn.embed_dim = pc.tsm.embed_dim = clip->config().embed_dim;
    olivia::model::Tpn tpn(pc.tpn);
    olivia::model::Tsm tsm(pc.tsm);
    olivia::model::Rng rng(8);
    tpn.init(rng);
    tsm.init(rng);
    olivia::model::write_model_version(
        model_dir, {clip.get(), &tpn, &tsm, pc, {}, nlohmann::json{{"created_by", "request_fuzz"}},
                    {"a person walks towards the robot in a hallway", "a group stands near the door"}});

    olivia::server::ServerConfig cfg;
    cfg.data_dir = (g_dir / "data").string();
    cfg.model_dir = model_dir.string();
    cfg.log_level = olivia::server::LogLevel::kError;  // one line per 5xx only
    cfg.max_image_pixels = 1'000'000;
    cfg.max_lidar_points = 4096;
    cfg.llu_batch = 100000;  // no llu_update job is queued by the captions created here
    g_app = new App(cfg);
    std::atexit(teardown);
    g_app->start_model_load();
    g_app->wait_model_load();
    if (const auto why = g_app->not_ready_reason(); !why.empty()) {
      std::fprintf(stderr, "request_fuzz: setup: the model did not load: %s\n", why.c_str());
      std::abort();
    }
    // Image 1 and caption 1, for the routes with an id.
    const std::string img = "{\"image\": \"" + base64(tiny_png(8, 6)) + "\"}";
    if (auto r = call(*g_app, "POST", "/v1/images", img, "application/json"); r.status != 201) {
      setup_failed("upload image 1", r);
    }
    if (auto r = call(*g_app, "POST", "/v1/images/1/captions", R"({"long": "a corridor", "short": "corridor"})",
                      "application/json");
        r.status != 201) {
      setup_failed("caption image 1", r);
    }
    return g_app;
  }();
  return *instance;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  app();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const Target& t = kTargets[data[0] % kTargets.size()];
  const char* ct = kContentTypes[(data[0] >> 3) % kContentTypes.size()];
  std::string body(reinterpret_cast<const char*>(data + 1), size - 1);
  const Response r = call(app(), t.method, t.path, std::move(body), ct);
  if (r.status >= 500 || r.status < 100) {
    std::fprintf(stderr, "request_fuzz: %s %s answered %d: %s\n", t.method, t.path, r.status, r.body.c_str());
    std::abort();
  }
  return 0;
}
