// CLIP image preprocessing (see olivia/model/preprocess.hpp).
#include "olivia/model/preprocess.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "olivia/model/error.hpp"

namespace olivia::model {
namespace {

[[noreturn]] void invalid(const std::string& what) {
  throw ModelError(ErrorKind::kInvalidArgument, "image: " + what);
}

std::uint32_t be16(const std::uint8_t* p) { return (std::uint32_t{p[0]} << 8) | p[1]; }
std::uint32_t be32(const std::uint8_t* p) {
  return (std::uint32_t{p[0]} << 24) | (std::uint32_t{p[1]} << 16) | (std::uint32_t{p[2]} << 8) |
         p[3];
}

constexpr std::uint8_t kPngSignature[8] = {0x89, 'P', 'N', 'G', 0x0D, 0x0A, 0x1A, 0x0A};

ImageInfo probe_png(const std::uint8_t* d, std::size_t n) {
  // signature (8), IHDR chunk: length (4) = 13, type (4), width (4), height (4), ...
  if (n < 33) invalid("truncated PNG header (" + std::to_string(n) + " bytes)");
  if (be32(d + 8) != 13 || std::memcmp(d + 12, "IHDR", 4) != 0)
    invalid("corrupt PNG: the first chunk is not IHDR");
  return {ImageFormat::kPng, be32(d + 16), be32(d + 20)};
}

// Walks the JPEG marker segments up to the first frame header (SOF0..SOF15 except the
// DHT/JPG/DAC markers C4, C8, CC).
ImageInfo probe_jpeg(const std::uint8_t* d, std::size_t n) {
  std::size_t pos = 2;
  while (true) {
    while (pos < n && d[pos] != 0xFF) ++pos;  // tolerate junk between segments
    while (pos < n && d[pos] == 0xFF) ++pos;  // fill bytes
    if (pos >= n) invalid("truncated JPEG: no frame header (SOF) found");
    const std::uint8_t m = d[pos++];
    if (m == 0xD8 || m == 0x01 || (m >= 0xD0 && m <= 0xD7)) continue;  // no payload
    if (m == 0xD9 || m == 0xDA) invalid("corrupt JPEG: image data before the frame header");
    if (pos + 2 > n) invalid("truncated JPEG header");
    const std::size_t len = be16(d + pos);
    if (len < 2) invalid("corrupt JPEG: bad segment length");
    const bool sof = m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC;
    if (sof) {
      if (len < 8 || pos + 7 > n) invalid("truncated JPEG frame header");
      return {ImageFormat::kJpeg, be16(d + pos + 5), be16(d + pos + 3)};
    }
    pos += len;
  }
}

// True when the bytes after the JPEG's first SOS hold an EOI marker (entropy-coded data
// never contains FF D9: FF is always stuffed or followed by a restart marker).
bool jpeg_has_end(const std::uint8_t* d, std::size_t n) {
  for (std::size_t k = n; k >= 2; --k)
    if (d[k - 2] == 0xFF && d[k - 1] == 0xD9) return true;
  return false;
}

bool png_has_end(const std::uint8_t* d, std::size_t n) {
  for (std::size_t k = n; k >= 4 + 33; --k)
    if (std::memcmp(d + k - 4, "IEND", 4) == 0) return true;
  return false;
}

// --- PIL's antialiased bicubic -----------------------------------------------------------

double bicubic(double x) {  // PIL's filter, a = -0.5
  constexpr double a = -0.5;
  x = std::abs(x);
  if (x < 1.0) return ((a + 2.0) * x - (a + 3.0)) * x * x + 1.0;
  if (x < 2.0) return (((x - 5.0) * x + 8.0) * x - 4.0) * a;
  return 0.0;
}

struct Taps {
  std::vector<int> first;  // per output index: first input index
  std::vector<int> count;
  std::vector<double> weights;  // [out, max_count]
  int max_count = 0;
};

// Weights for output indices [out_first, out_first + out_n) of an in_size -> out_size pass.
Taps make_taps(int in_size, int out_size, int out_first, int out_n) {
  const double scale = static_cast<double>(in_size) / out_size;
  const double filter_scale = std::max(scale, 1.0);
  const double support = 2.0 * filter_scale;
  Taps t;
  t.max_count = static_cast<int>(std::ceil(support)) * 2 + 1;
  t.first.resize(out_n);
  t.count.resize(out_n);
  t.weights.assign(static_cast<std::size_t>(out_n) * t.max_count, 0.0);
  for (int o = 0; o < out_n; ++o) {
    const double center = (out_first + o + 0.5) * scale;
    const int lo = std::max(static_cast<int>(center - support + 0.5), 0);
    const int hi = std::min(static_cast<int>(center + support + 0.5), in_size);
    const int count = std::min(hi - lo, t.max_count);
    double* w = &t.weights[static_cast<std::size_t>(o) * t.max_count];
    double total = 0.0;
    for (int j = 0; j < count; ++j) {
      w[j] = bicubic((j + lo - center + 0.5) / filter_scale);
      total += w[j];
    }
    if (total != 0.0)
      for (int j = 0; j < count; ++j) w[j] /= total;
    t.first[o] = lo;
    t.count[o] = count;
  }
  return t;
}

std::uint8_t clip8(double v) {
  const double r = std::floor(v + 0.5);
  return static_cast<std::uint8_t>(std::clamp(r, 0.0, 255.0));
}

// Resizes to resized_w x resized_h and returns only the N x N crop at (crop_x, crop_y),
// as RGB8; horizontal pass first, rounding to 8 bits after each pass (as PIL).
std::vector<std::uint8_t> pil_resize_crop(const std::uint8_t* rgb, int w, int h,
                                          std::size_t stride, const ResizeCrop& g, int n) {
  const Taps tx = make_taps(w, g.resized_width, g.crop_x, n);
  const Taps ty = make_taps(h, g.resized_height, g.crop_y, n);
  // Only the input rows the vertical pass reads.
  const int row_lo = ty.first.front();
  const int row_hi = ty.first.back() + ty.count.back();
  std::vector<std::uint8_t> mid(static_cast<std::size_t>(row_hi - row_lo) * n * 3);
  for (int y = row_lo; y < row_hi; ++y) {
    const std::uint8_t* src = rgb + static_cast<std::size_t>(y) * stride;
    std::uint8_t* dst = &mid[static_cast<std::size_t>(y - row_lo) * n * 3];
    for (int o = 0; o < n; ++o) {
      const double* wt = &tx.weights[static_cast<std::size_t>(o) * tx.max_count];
      double acc[3] = {0, 0, 0};
      for (int j = 0; j < tx.count[o]; ++j) {
        const std::uint8_t* p = src + static_cast<std::size_t>(tx.first[o] + j) * 3;
        acc[0] += wt[j] * p[0];
        acc[1] += wt[j] * p[1];
        acc[2] += wt[j] * p[2];
      }
      for (int c = 0; c < 3; ++c) dst[o * 3 + c] = clip8(acc[c]);
    }
  }
  std::vector<std::uint8_t> out(static_cast<std::size_t>(n) * n * 3);
  for (int o = 0; o < n; ++o) {
    const double* wt = &ty.weights[static_cast<std::size_t>(o) * ty.max_count];
    for (int x = 0; x < n * 3; ++x) {
      double acc = 0.0;
      for (int j = 0; j < ty.count[o]; ++j)
        acc += wt[j] * mid[static_cast<std::size_t>(ty.first[o] + j - row_lo) * n * 3 + x];
      out[static_cast<std::size_t>(o) * n * 3 + x] = clip8(acc);
    }
  }
  return out;
}

std::vector<std::uint8_t> opencv_resize_crop(const std::uint8_t* rgb, int w, int h,
                                             std::size_t stride, const ResizeCrop& g, int n) {
  const cv::Mat src(h, w, CV_8UC3, const_cast<std::uint8_t*>(rgb), stride);
  cv::Mat resized;
  cv::resize(src, resized, cv::Size(g.resized_width, g.resized_height), 0, 0, cv::INTER_CUBIC);
  const cv::Mat crop = resized(cv::Rect(g.crop_x, g.crop_y, n, n)).clone();
  return std::vector<std::uint8_t>(crop.data, crop.data + crop.total() * 3);
}

}  // namespace

ImageInfo probe_image(const std::uint8_t* data, std::size_t size, const ImageLimits& limits) {
  if (data == nullptr || size == 0) invalid("empty image");
  if (size > limits.max_bytes)
    throw ModelError(ErrorKind::kTooLarge, "image: " + std::to_string(size) +
                                               " bytes is over the limit of " +
                                               std::to_string(limits.max_bytes));
  ImageInfo info{};
  if (size >= 8 && std::memcmp(data, kPngSignature, 8) == 0) {
    info = probe_png(data, size);
  } else if (size >= 3 && data[0] == 0xFF && data[1] == 0xD8 && data[2] == 0xFF) {
    info = probe_jpeg(data, size);
  } else if (size < 8) {
    invalid("truncated image (" + std::to_string(size) + " bytes)");
  } else {
    throw ModelError(ErrorKind::kUnsupported, "image: not a PNG or JPEG file");
  }
  const char* fmt = info.format == ImageFormat::kPng ? "PNG" : "JPEG";
  if (info.width == 0 || info.height == 0)
    invalid(std::string("corrupt ") + fmt + ": zero width or height");
  if (info.width > limits.max_side || info.height > limits.max_side ||
      std::uint64_t{info.width} * info.height > limits.max_pixels)
    throw ModelError(ErrorKind::kTooLarge,
                     std::string("image: ") + fmt + " of " + std::to_string(info.width) + "x" +
                         std::to_string(info.height) + " is over the limit of " +
                         std::to_string(limits.max_pixels) + " pixels / " +
                         std::to_string(limits.max_side) + " per side");
  return info;
}

namespace {

// Decodes at 1/factor (factor > 1 only for JPEG: libjpeg's DCT scaling, whose output is
// ceil(original / factor) on each side) and converts to RGB.
RgbImage decode_checked(const std::uint8_t* data, std::size_t size, const ImageInfo& info,
                        int factor) {
  if (info.format == ImageFormat::kJpeg && !jpeg_has_end(data, size))
    invalid("truncated JPEG: no end-of-image marker");
  if (info.format == ImageFormat::kPng && !png_has_end(data, size))
    invalid("truncated PNG: no IEND chunk");
  int flags = cv::IMREAD_COLOR;
  if (factor == 2) flags = cv::IMREAD_REDUCED_COLOR_2;
  if (factor == 4) flags = cv::IMREAD_REDUCED_COLOR_4;
  if (factor == 8) flags = cv::IMREAD_REDUCED_COLOR_8;
  cv::Mat bgr;
  try {
    const cv::Mat buf(1, static_cast<int>(size), CV_8U, const_cast<std::uint8_t*>(data));
    bgr = cv::imdecode(buf, flags | cv::IMREAD_IGNORE_ORIENTATION);
  } catch (const cv::Exception& e) {
    invalid(std::string("corrupt image: ") + e.what());
  }
  const char* fmt = info.format == ImageFormat::kPng ? "PNG" : "JPEG";
  if (bgr.empty() || bgr.type() != CV_8UC3)
    invalid(std::string("corrupt ") + fmt + ": cannot be decoded");
  const auto reduced = [factor](std::uint32_t v) {
    return static_cast<int>((v + static_cast<std::uint32_t>(factor) - 1) / factor);
  };
  if (bgr.cols != reduced(info.width) || bgr.rows != reduced(info.height))
    invalid(std::string("corrupt ") + fmt + ": decoded size differs from its header");
  RgbImage out;
  out.width = bgr.cols;
  out.height = bgr.rows;
  out.pixels.resize(static_cast<std::size_t>(out.width) * out.height * 3);
  cv::Mat rgb(out.height, out.width, CV_8UC3, out.pixels.data());
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return out;
}

}  // namespace

RgbImage decode_image(const std::uint8_t* data, std::size_t size, const ImageLimits& limits) {
  const ImageInfo info = probe_image(data, size, limits);
  return decode_checked(data, size, info, 1);
}

int reduced_decode_factor(ImageFormat format, std::uint32_t width, std::uint32_t height,
                          int image_size) {
  if (format != ImageFormat::kJpeg || image_size <= 0) return 1;
  const std::uint64_t short_side = std::min(width, height);
  const std::uint64_t need =
      std::uint64_t{kReducedDecodeMultiple} * static_cast<std::uint64_t>(image_size);
  for (const std::uint64_t k : {8, 4, 2})
    if ((short_side + k - 1) / k >= need) return static_cast<int>(k);
  return 1;
}

ModelImage decode_image_for_model(const std::uint8_t* data, std::size_t size, int image_size,
                                  const ImageLimits& limits) {
  ModelImage out;
  out.original = probe_image(data, size, limits);
  out.factor = reduced_decode_factor(out.original.format, out.original.width,
                                     out.original.height, image_size);
  out.rgb = decode_checked(data, size, out.original, out.factor);
  return out;
}

void PreprocessConfig::validate() const {
  std::string problems;
  auto add = [&problems](const std::string& p) { problems += (problems.empty() ? "" : "; ") + p; };
  if (image_size < 1 || image_size > 4096)
    add("image_size must be in 1..4096 (got " + std::to_string(image_size) + ")");
  for (int c = 0; c < 3; ++c) {
    if (!std::isfinite(mean[c])) add("mean[" + std::to_string(c) + "] is not finite");
    if (!std::isfinite(std[c]) || !(std[c] > 0.0f))
      add("std[" + std::to_string(c) + "] must be positive and finite");
  }
  if (!problems.empty()) throw ModelError(ErrorKind::kInvalidArgument, "preprocess: " + problems);
}

ResizeCrop clip_resize_crop(int width, int height, int size) {
  if (width <= 0 || height <= 0 || size <= 0) invalid("width, height and size must be positive");
  ResizeCrop g{};
  const int short_side = std::min(width, height), long_side = std::max(width, height);
  // torchvision: int(size * long / short), a float division then truncation.
  const int new_long = static_cast<int>(static_cast<double>(std::int64_t{size} * long_side) /
                                        static_cast<double>(short_side));
  g.resized_width = width <= height ? size : new_long;
  g.resized_height = width <= height ? new_long : size;
  // CenterCrop: int(round((dim - size) / 2.0)), Python's round (ties to even).
  g.crop_x = static_cast<int>(std::nearbyint((g.resized_width - size) / 2.0));
  g.crop_y = static_cast<int>(std::nearbyint((g.resized_height - size) / 2.0));
  return g;
}

std::vector<float> preprocess_rgb(const std::uint8_t* rgb, int width, int height,
                                  const PreprocessConfig& config, std::size_t row_stride) {
  config.validate();
  if (rgb == nullptr) invalid("null RGB buffer");
  if (width <= 0 || height <= 0)
    invalid("RGB buffer of " + std::to_string(width) + "x" + std::to_string(height));
  if (row_stride == 0) row_stride = static_cast<std::size_t>(width) * 3;
  if (row_stride < static_cast<std::size_t>(width) * 3) invalid("row stride below width * 3");
  const int n = config.image_size;
  const ResizeCrop g = clip_resize_crop(width, height, n);
  const std::vector<std::uint8_t> crop =
      config.filter == ResizeFilter::kPilBicubic
          ? pil_resize_crop(rgb, width, height, row_stride, g, n)
          : opencv_resize_crop(rgb, width, height, row_stride, g, n);
  // ToTensor + Normalize, in float32 as torch does: (x / 255 - mean) / std, CHW.
  const std::size_t plane = static_cast<std::size_t>(n) * n;
  std::vector<float> out(3 * plane);
  for (std::size_t p = 0; p < plane; ++p)
    for (int c = 0; c < 3; ++c)
      out[c * plane + p] = (static_cast<float>(crop[p * 3 + c]) / 255.0f - config.mean[c]) /
                           config.std[c];
  return out;
}

std::vector<float> preprocess_rgb(const RgbImage& image, const PreprocessConfig& config) {
  if (image.pixels.size() != static_cast<std::size_t>(image.width) * image.height * 3 ||
      image.width <= 0 || image.height <= 0)
    invalid("RgbImage pixels do not match its size");
  return preprocess_rgb(image.pixels.data(), image.width, image.height, config);
}

std::vector<float> preprocess_image(const std::uint8_t* data, std::size_t size,
                                    const PreprocessConfig& config) {
  config.validate();
  return preprocess_rgb(decode_image_for_model(data, size, config.image_size, config.limits).rgb,
                        config);
}

}  // namespace olivia::model
