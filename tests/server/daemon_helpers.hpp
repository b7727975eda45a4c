// Helpers for the daemon's tests: a random lite model version directory, tiny PNG
// encoding without OpenCV, base64, float32 point packing, JSON requests.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "olivia/model/clip.hpp"
#include "olivia/model/pipeline.hpp"
#include "olivia/server/app.hpp"
#include "test_support.hpp"

namespace olivia::test {

// A complete model version directory (model/README.md) with random lite weights:
// SC-CLIP, TPN and TSM, a byte-level tokenizer (no merges) and the given seed
// captions as its bank.jsonl. `dir` must not exist or be empty.
inline std::filesystem::path write_lite_model(const std::filesystem::path& dir, std::uint64_t seed = 7,
                                              const std::vector<std::string>& seeds = {}) {
  std::error_code ec;
  if (std::filesystem::is_directory(dir, ec) && std::filesystem::is_empty(dir, ec)) std::filesystem::remove(dir, ec);
  auto clip = model::ClipModel::random(model::ClipConfig::preset("lite"), seed);
  model::PipelineConfig pc;
  pc.tpn.embed_dim = pc.tsm.embed_dim = clip->config().embed_dim;
  model::Tpn tpn(pc.tpn);
  model::Tsm tsm(pc.tsm);
  model::Rng rng(seed + 1);
  tpn.init(rng);
  tsm.init(rng);
  model::write_model_version(dir, {clip.get(), &tpn, &tsm, pc, {}, nlohmann::json{{"created_by", "test"}}, seeds});
  return dir;
}

inline std::uint32_t crc32_of(const std::string& s) {
  std::uint32_t c = 0xffffffffu;
  for (unsigned char ch : s) {
    c ^= ch;
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xedb88320u & (0u - (c & 1u)));
  }
  return ~c;
}

inline void put_be32(std::string& out, std::uint32_t v) {
  for (int i = 3; i >= 0; --i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

inline void png_chunk(std::string& out, const char* type, const std::string& data) {
  put_be32(out, static_cast<std::uint32_t>(data.size()));
  std::string td = std::string(type, 4) + data;
  out += td;
  put_be32(out, crc32_of(td));
}

// An RGB PNG (zlib "stored" blocks, no compression) of width x height pixels.
inline std::string encode_png(int w, int h, const std::vector<std::uint8_t>& rgb) {
  std::string raw;
  for (int y = 0; y < h; ++y) {
    raw.push_back('\0');
    raw.append(reinterpret_cast<const char*>(rgb.data()) + static_cast<std::size_t>(y) * w * 3, static_cast<std::size_t>(w) * 3);
  }
  std::string z = "\x78\x01";
  std::uint32_t a = 1, b = 0;
  for (unsigned char ch : raw) {
    a = (a + ch) % 65521;
    b = (b + a) % 65521;
  }
  for (std::size_t off = 0; off < raw.size() || off == 0; off += 65535) {
    const std::size_t n = std::min<std::size_t>(65535, raw.size() - off);
    z.push_back(off + n >= raw.size() ? '\x01' : '\x00');
    z.push_back(static_cast<char>(n & 0xff));
    z.push_back(static_cast<char>(n >> 8));
    z.push_back(static_cast<char>(~n & 0xff));
    z.push_back(static_cast<char>((~n >> 8) & 0xff));
    z.append(raw, off, n);
    if (raw.empty()) break;
  }
  put_be32(z, (b << 16) | a);
  std::string png = "\x89PNG\r\n\x1a\n";
  std::string ihdr;
  put_be32(ihdr, static_cast<std::uint32_t>(w));
  put_be32(ihdr, static_cast<std::uint32_t>(h));
  ihdr += std::string("\x08\x02\x00\x00\x00", 5);
  png_chunk(png, "IHDR", ihdr);
  png_chunk(png, "IDAT", z);
  png_chunk(png, "IEND", "");
  return png;
}

// A distinct synthetic frame: a floor gradient and a few coloured blocks ("people").
inline std::string synthetic_frame(std::uint64_t seed, int w = 96, int h = 72) {
  std::mt19937_64 rng(seed);
  std::vector<std::uint8_t> px(static_cast<std::size_t>(w) * h * 3);
  std::uniform_int_distribution<int> col(0, 255);
  const int base[3] = {col(rng), col(rng), col(rng)};
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c) px[(static_cast<std::size_t>(y) * w + x) * 3 + c] = static_cast<std::uint8_t>((base[c] + y * 2) % 256);
  for (int k = 0; k < 4; ++k) {
    const int x0 = col(rng) % (w - 10), y0 = col(rng) % (h - 20), cw = 6 + col(rng) % 20, ch = 10 + col(rng) % 30;
    const int cc[3] = {col(rng), col(rng), col(rng)};
    for (int y = y0; y < std::min(h, y0 + ch); ++y)
      for (int x = x0; x < std::min(w, x0 + cw); ++x)
        for (int c = 0; c < 3; ++c) px[(static_cast<std::size_t>(y) * w + x) * 3 + c] = static_cast<std::uint8_t>(cc[c]);
  }
  return encode_png(w, h, px);
}

inline std::string b64(const std::string& in) {
  static const char* t = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  std::size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const std::uint32_t n = (std::uint8_t(in[i]) << 16) | (std::uint8_t(in[i + 1]) << 8) | std::uint8_t(in[i + 2]);
    out += {t[(n >> 18) & 63], t[(n >> 12) & 63], t[(n >> 6) & 63], t[n & 63]};
  }
  if (i + 1 == in.size()) {
    const std::uint32_t n = std::uint8_t(in[i]) << 16;
    out += {t[(n >> 18) & 63], t[(n >> 12) & 63], '=', '='};
  } else if (i + 2 == in.size()) {
    const std::uint32_t n = (std::uint8_t(in[i]) << 16) | (std::uint8_t(in[i + 1]) << 8);
    out += {t[(n >> 18) & 63], t[(n >> 12) & 63], t[(n >> 6) & 63], '='};
  }
  return out;
}

inline std::string xyz_bytes(const std::vector<std::array<float, 3>>& pts) {
  return std::string(reinterpret_cast<const char*>(pts.data()), pts.size() * 12);
}

inline std::vector<std::array<float, 3>> ring_points(int n, float r = 3.0f) {
  std::vector<std::array<float, 3>> pts;
  for (int i = 0; i < n; ++i) {
    const float a = 6.2831853f * static_cast<float>(i) / static_cast<float>(n);
    pts.push_back({r * std::cos(a), r * std::sin(a), 0.2f});
  }
  return pts;
}

inline nlohmann::json plan_body(std::uint64_t seed, bool store = true) {
  return {{"image", b64(synthetic_frame(seed))},
          {"lidar", {{"format", "xyz_f32"}, {"data", b64(xyz_bytes(ring_points(64)))}}},
          {"goal", {{"x", 4.0}, {"y", 0.5}, {"phi", 0.0}}},
          {"robot_id", "jackal-3"},
          {"store", store}};
}

// A request through App::handle, without sockets.
inline server::Response call(server::App& app, const std::string& method, const std::string& path,
                             const std::string& body = "", const std::string& auth = "",
                             const std::string& content_type = "application/json") {
  server::Request r;
  r.method = method;
  auto q = path.find('?');
  r.path = path.substr(0, q);
  if (q != std::string::npos) {
    std::string qs = path.substr(q + 1);
    std::size_t pos = 0;
    while (pos <= qs.size()) {
      auto amp = qs.find('&', pos);
      auto kv = qs.substr(pos, amp == std::string::npos ? std::string::npos : amp - pos);
      auto eq = kv.find('=');
      if (!kv.empty()) r.query.emplace(kv.substr(0, eq), eq == std::string::npos ? "" : kv.substr(eq + 1));
      if (amp == std::string::npos) break;
      pos = amp + 1;
    }
  }
  r.body = body;
  if (!body.empty()) r.headers.emplace("content-type", content_type);
  if (!auth.empty()) r.headers.emplace("authorization", "Bearer " + auth);
  return app.handle(r);
}

inline nlohmann::json body_json(const server::Response& r) {
  auto j = nlohmann::json::parse(r.body, nullptr, false);
  return j;
}

}  // namespace olivia::test
