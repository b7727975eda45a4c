// Fuzzes image decoding and CLIP preprocessing of olivia_model (preprocess.hpp):
// probe_image, decode_image and preprocess_image. olivia::Error is the expected
// rejection; any other exception escapes and libFuzzer reports it, as it does a crash
// or a sanitizer finding.
//
// Input: byte 0 picks the limits and the resampler, the rest is the encoded image.
// The limits stay small so that a header claiming a large image is refused early
// rather than decoded (the fuzzer's memory limit is far below the library defaults).
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "olivia/model/error.hpp"
#include "olivia/model/preprocess.hpp"

namespace {
namespace m = olivia::model;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const std::uint8_t flags = data[0];
  const std::uint8_t* img = data + 1;
  const std::size_t n = size - 1;

  m::ImageLimits limits;
  limits.max_pixels = (flags & 1) ? 4096 : 1'000'000;
  limits.max_side = (flags & 2) ? 64 : 4096;

  try {
    const auto info = m::probe_image(img, n, limits);
    if (info.width == 0 || info.height == 0) std::abort();
    if (info.width > limits.max_side || info.height > limits.max_side) std::abort();
    if (static_cast<std::uint64_t>(info.width) * info.height > limits.max_pixels) std::abort();
  } catch (const olivia::Error&) {
  }

  try {
    const auto rgb = m::decode_image(img, n, limits);
    if (rgb.width <= 0 || rgb.height <= 0) std::abort();
    if (rgb.pixels.size() != static_cast<std::size_t>(rgb.width) * rgb.height * 3) std::abort();
  } catch (const olivia::Error&) {
  }

  try {
    m::PreprocessConfig cfg;
    cfg.image_size = (flags & 4) ? 7 : 32;
    cfg.filter = (flags & 8) ? m::ResizeFilter::kOpenCvBicubic : m::ResizeFilter::kPilBicubic;
    cfg.limits = limits;
    const auto chw = m::preprocess_image(img, n, cfg);
    if (chw.size() != static_cast<std::size_t>(3 * cfg.image_size * cfg.image_size)) std::abort();
    for (float v : chw) {
      if (!std::isfinite(v)) std::abort();
    }
  } catch (const olivia::Error&) {
  }
  return 0;
}
