// CLIP image preprocessing for the image encoder F_I (SCIE, paper IV-A).
//
// Decodes PNG or JPEG from memory (OpenCV, kept out of this header), then does what
// CLIP's torchvision transform does on a PIL image:
//   Resize(N, BICUBIC) of the shortest side (long side = int(N * long / short)),
//   CenterCrop(N) (offsets int(round((size - N) / 2)), ties to even as Python's round),
//   convert("RGB"), ToTensor (/255), Normalize(CLIP mean, CLIP std).
// The default resampler reimplements PIL's antialiased bicubic (a = -0.5, support widened
// by the downscale factor, separable, horizontal then vertical, 8-bit rounding after each
// pass); it matches PIL to within one grey level. ResizeFilter::kOpenCvBicubic uses
// cv::resize(INTER_CUBIC) instead (a = -0.75, no antialiasing; faster, aliases on large
// downscales).
// Colour: grey and palette images are expanded to RGB, alpha is dropped (as PIL's
// convert("RGB")); JPEG EXIF orientation is ignored (as CLIP's PIL pipeline).
// All entry points throw olivia::model::ModelError and never crash on arbitrary bytes.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace olivia::model {

enum class ImageFormat { kPng, kJpeg };

struct ImageLimits {
  std::size_t max_bytes = std::size_t{64} << 20;  // encoded size, bytes
  std::uint64_t max_pixels = 50'000'000;          // width * height, read from the header
  std::uint32_t max_side = 32768;                 // pixels, either dimension
};

struct ImageInfo {
  ImageFormat format;
  std::uint32_t width, height;
};

// Reads format and size from the PNG IHDR or JPEG SOF header without decoding.
// Throws ModelError: kInvalidArgument (empty, truncated or corrupt header, zero size),
// kUnsupported (neither PNG nor JPEG), kTooLarge (over `limits`).
ImageInfo probe_image(const std::uint8_t* data, std::size_t size, const ImageLimits& limits = {});

// An 8-bit RGB image, rows top to bottom, pixels interleaved R, G, B.
struct RgbImage {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> pixels;  // [height, width, 3]
};

// probe_image, then a full decode; also rejects truncated files (a JPEG without its
// end-of-image marker, a PNG without IEND) and anything OpenCV cannot decode
// (kInvalidArgument).
RgbImage decode_image(const std::uint8_t* data, std::size_t size, const ImageLimits& limits = {});

enum class ResizeFilter {
  kPilBicubic,     // PIL / torchvision's antialiased bicubic (CLIP's training pipeline)
  kOpenCvBicubic,  // cv::resize INTER_CUBIC
};

inline constexpr std::array<float, 3> kClipMean = {0.48145466f, 0.4578275f, 0.40821073f};
inline constexpr std::array<float, 3> kClipStd = {0.26862954f, 0.26130258f, 0.27577711f};

struct PreprocessConfig {
  int image_size = 224;  // N: output is 3 x N x N (from the model's config)
  ResizeFilter filter = ResizeFilter::kPilBicubic;
  std::array<float, 3> mean = kClipMean;
  std::array<float, 3> std = kClipStd;
  ImageLimits limits;
  // Throws ModelError kInvalidArgument listing every problem (size outside 1..4096,
  // a std that is not positive and finite, a mean that is not finite).
  void validate() const;
};

// The resize and crop of CLIP's transform for a width x height image.
struct ResizeCrop {
  int resized_width, resized_height;  // shortest side == size
  int crop_x, crop_y;                 // top-left of the size x size crop in the resized image
};
ResizeCrop clip_resize_crop(int width, int height, int size);

// From an RGB buffer (e.g. a simulator render): row_stride in bytes, 0 means width * 3.
// Returns CHW floats, [3, N, N], normalised. Throws kInvalidArgument on a null buffer,
// non-positive sizes or a stride below width * 3.
std::vector<float> preprocess_rgb(const std::uint8_t* rgb, int width, int height,
                                  const PreprocessConfig& config = {}, std::size_t row_stride = 0);
std::vector<float> preprocess_rgb(const RgbImage& image, const PreprocessConfig& config = {});

// --- Decoding at the cost of the model, not of the camera --------------------------------
// A JPEG is decoded at 1/2, 1/4 or 1/8 of its size where that leaves enough pixels for
// the model: libjpeg scales in the DCT domain (OpenCV's IMREAD_REDUCED_COLOR_k), so the
// reduced decode costs a fraction of the full one and is itself a low-pass. The factor is
// the largest k in {1, 2, 4, 8} whose reduced shorter side, ceil(short / k), is still at
// least kReducedDecodeMultiple * image_size; the antialiased resize to image_size then
// does the rest. PNG has no reduced read: factor 1 (full decode). Every path that feeds
// the image encoder from encoded bytes (the daemon's uploads, olivia train / embed, the
// LLU fine-tune from stored images) goes through decode_image_for_model, so training and
// serving see the same pixels.
inline constexpr int kReducedDecodeMultiple = 2;

// The reduction factor (1, 2, 4 or 8) for an image of width x height in format f feeding
// a model of input size image_size (image_size <= 0: 1, a full decode).
int reduced_decode_factor(ImageFormat format, std::uint32_t width, std::uint32_t height,
                          int image_size);

struct ModelImage {
  ImageInfo original;  // format and size from the header (what a caller reports)
  int factor = 1;      // decoded at ceil(original / factor)
  RgbImage rgb;
};

// probe_image with limits (checked on the original size, before anything is decoded), the
// same truncation checks as decode_image, then a decode at reduced_decode_factor's size.
// image_size <= 0 decodes at full size (decode_image).
ModelImage decode_image_for_model(const std::uint8_t* data, std::size_t size, int image_size,
                                  const ImageLimits& limits = {});

// decode_image_for_model with config.image_size and config.limits, then preprocess_rgb.
std::vector<float> preprocess_image(const std::uint8_t* data, std::size_t size,
                                    const PreprocessConfig& config = {});

}  // namespace olivia::model
