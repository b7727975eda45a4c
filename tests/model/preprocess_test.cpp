// Tests for CLIP image preprocessing (model/src/preprocess.cpp). Test images are made
// with OpenCV's encoders (tests/model/tokenizer.cmake gives this target OpenCV).
#include "olivia/model/preprocess.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <tuple>

#include "olivia/model/error.hpp"

namespace olivia::model {
namespace {

using Bytes = std::vector<std::uint8_t>;

// `bgr_or_gray` in OpenCV's channel order; ext ".png" or ".jpg".
Bytes encode(const cv::Mat& image, const std::string& ext, int jpeg_quality = 95) {
  Bytes out;
  std::vector<int> params;
  if (ext == ".jpg") params = {cv::IMWRITE_JPEG_QUALITY, jpeg_quality};
  EXPECT_TRUE(cv::imencode(ext, image, out, params));
  return out;
}

cv::Mat solid_bgr(int w, int h, int r, int g, int b) {
  return cv::Mat(h, w, CV_8UC3, cv::Scalar(b, g, r));
}

float normalised(int value, int channel) {
  return (static_cast<float>(value) / 255.0f - kClipMean[channel]) / kClipStd[channel];
}

float at(const std::vector<float>& chw, int n, int c, int y, int x) {
  return chw[static_cast<std::size_t>(c) * n * n + static_cast<std::size_t>(y) * n + x];
}

ErrorKind kind_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const ModelError& e) {
    return e.kind();
  }
  ADD_FAILURE() << "expected a ModelError";
  return ErrorKind::kInternal;
}

TEST(Geometry, MatchesTorchvisionResizeAndCenterCrop) {
  ResizeCrop g = clip_resize_crop(640, 480, 224);
  EXPECT_EQ(g.resized_width, 298);  // int(224 * 640 / 480) = int(298.67)
  EXPECT_EQ(g.resized_height, 224);
  EXPECT_EQ(g.crop_x, 37);
  EXPECT_EQ(g.crop_y, 0);
  g = clip_resize_crop(480, 640, 224);
  EXPECT_EQ(g.resized_width, 224);
  EXPECT_EQ(g.resized_height, 298);
  EXPECT_EQ(g.crop_y, 37);
  EXPECT_EQ(clip_resize_crop(225, 224, 224).crop_x, 0);  // round(0.5) == 0 (ties to even)
  EXPECT_EQ(clip_resize_crop(227, 224, 224).crop_x, 2);  // round(1.5) == 2
  g = clip_resize_crop(10, 10, 336);
  EXPECT_EQ(g.resized_width, 336);
  EXPECT_EQ(g.crop_x, 0);
  EXPECT_EQ(kind_of([] { (void)clip_resize_crop(0, 5, 5); }), ErrorKind::kInvalidArgument);
}

TEST(Preprocess, SolidPngGivesExactNormalisedValues) {
  const Bytes png = encode(solid_bgr(300, 200, 200, 100, 50), ".png");
  for (ResizeFilter f : {ResizeFilter::kPilBicubic, ResizeFilter::kOpenCvBicubic}) {
    PreprocessConfig cfg;
    cfg.image_size = 64;
    cfg.filter = f;
    const auto out = preprocess_image(png.data(), png.size(), cfg);
    ASSERT_EQ(out.size(), 3u * 64 * 64);
    const int rgb[3] = {200, 100, 50};
    for (int c = 0; c < 3; ++c)
      for (int p = 0; p < 64 * 64; ++p) ASSERT_EQ(out[c * 64 * 64 + p], normalised(rgb[c], c));
  }
}

TEST(Preprocess, SolidJpegIsCloseToItsColour) {
  const Bytes jpg = encode(solid_bgr(160, 120, 30, 144, 220), ".jpg");
  PreprocessConfig cfg;
  cfg.image_size = 32;
  const auto out = preprocess_image(jpg.data(), jpg.size(), cfg);
  const int rgb[3] = {30, 144, 220};
  for (int c = 0; c < 3; ++c)
    for (int p = 0; p < 32 * 32; ++p)
      ASSERT_NEAR(out[c * 32 * 32 + p], normalised(rgb[c], c), 3.0f / 255.0f / kClipStd[c]);
}

TEST(Preprocess, SquareInputOfTheRightSizeIsOnlyNormalised) {
  const int n = 48;
  std::mt19937 rng(3);
  Bytes rgb(static_cast<std::size_t>(n) * n * 3);
  for (auto& v : rgb) v = static_cast<std::uint8_t>(rng());
  PreprocessConfig cfg;
  cfg.image_size = n;
  const auto out = preprocess_rgb(rgb.data(), n, n, cfg);
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x)
      for (int c = 0; c < 3; ++c)
        ASSERT_EQ(at(out, n, c, y, x), normalised(rgb[(y * n + x) * 3 + c], c));
  // A padded row stride gives the same result.
  const std::size_t stride = n * 3 + 7;
  Bytes padded(stride * n, 0xAB);
  for (int y = 0; y < n; ++y) std::copy_n(&rgb[y * n * 3], n * 3, &padded[y * stride]);
  EXPECT_EQ(preprocess_rgb(padded.data(), n, n, cfg, stride), out);
}

TEST(Preprocess, WideImageIsCroppedAtItsCentre) {
  // 448 x 224 gradient: shortest side is already 224, so the crop is columns 112..335.
  const int w = 448, h = 224;
  cv::Mat img(h, w, CV_8UC3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) img.at<cv::Vec3b>(y, x) = cv::Vec3b(0, static_cast<uchar>(y), static_cast<uchar>(x / 2));
  const Bytes png = encode(img, ".png");
  const auto out = preprocess_image(png.data(), png.size());
  for (int y = 0; y < 224; y += 17)
    for (int x = 0; x < 224; x += 13) {
      ASSERT_EQ(at(out, 224, 0, y, x), normalised((x + 112) / 2, 0)) << x;
      ASSERT_EQ(at(out, 224, 1, y, x), normalised(y, 1));
      ASSERT_EQ(at(out, 224, 2, y, x), normalised(0, 2));
    }
}

TEST(Preprocess, DownscaledGradientStaysLinear) {
  // Bicubic reproduces a linear ramp away from the borders.
  const int w = 256, h = 256, n = 64;
  Bytes rgb(w * h * 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      rgb[(y * w + x) * 3 + 0] = static_cast<std::uint8_t>(x);
      rgb[(y * w + x) * 3 + 1] = static_cast<std::uint8_t>(255 - y);
      rgb[(y * w + x) * 3 + 2] = 128;
    }
  PreprocessConfig cfg;
  cfg.image_size = n;
  const auto out = preprocess_rgb(rgb.data(), w, h, cfg);
  for (int k = 3; k < n - 3; ++k) {
    const double centre = (k + 0.5) * 4.0 - 0.5;  // input coordinate of output pixel k
    EXPECT_NEAR(at(out, n, 0, 10, k), normalised(0, 0) + centre / 255.0 / kClipStd[0],
                0.6 / 255.0 / kClipStd[0]);
    EXPECT_NEAR(at(out, n, 1, k, 10), normalised(255, 1) - centre / 255.0 / kClipStd[1],
                0.6 / 255.0 / kClipStd[1]);
  }
}

TEST(Preprocess, CropGeometryOnBandedImages) {
  // Landscape 300 x 200: red | green (200 columns) | blue. Resized to 150 x 100 and
  // cropped at x = 25, exactly the green band remains; only edges see the neighbours.
  for (bool portrait : {false, true}) {
    const int w = portrait ? 200 : 300, h = portrait ? 300 : 200;
    cv::Mat img(h, w, CV_8UC3);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const int t = portrait ? y : x;
        img.at<cv::Vec3b>(y, x) = t < 50 ? cv::Vec3b(0, 0, 255)
                                  : t < 250 ? cv::Vec3b(0, 255, 0)
                                            : cv::Vec3b(255, 0, 0);
      }
    const Bytes png = encode(img, ".png");
    PreprocessConfig cfg;
    cfg.image_size = 100;
    const auto out = preprocess_image(png.data(), png.size(), cfg);
    for (int k = 3; k < 97; ++k) {
      const int y = portrait ? k : 50, x = portrait ? 50 : k;
      ASSERT_EQ(at(out, 100, 0, y, x), normalised(0, 0)) << k;
      ASSERT_EQ(at(out, 100, 1, y, x), normalised(255, 1)) << k;
    }
    // Symmetric bleed: red into the first pixel as much as blue into the last one.
    const float first_r = portrait ? at(out, 100, 0, 0, 50) : at(out, 100, 0, 50, 0);
    const float last_b = portrait ? at(out, 100, 2, 99, 50) : at(out, 100, 2, 50, 99);
    EXPECT_GT(first_r, normalised(0, 0));
    EXPECT_NEAR((first_r - normalised(0, 0)) * kClipStd[0], (last_b - normalised(0, 2)) * kClipStd[2],
                1.5f / 255.0f);
  }
}

TEST(Decode, ChannelsGreyAndAlpha) {
  const Bytes red = encode(solid_bgr(3, 2, 255, 0, 0), ".png");
  const RgbImage img = decode_image(red.data(), red.size());
  ASSERT_EQ(img.width, 3);
  ASSERT_EQ(img.height, 2);
  EXPECT_EQ(img.pixels[0], 255);  // R first
  EXPECT_EQ(img.pixels[1], 0);
  EXPECT_EQ(img.pixels[2], 0);
  const Bytes grey = encode(cv::Mat(4, 5, CV_8UC1, cv::Scalar(77)), ".png");
  const RgbImage g = decode_image(grey.data(), grey.size());
  EXPECT_EQ(g.pixels, Bytes(4 * 5 * 3, 77));
  const Bytes rgba = encode(cv::Mat(4, 5, CV_8UC4, cv::Scalar(10, 20, 30, 0)), ".png");
  const RgbImage a = decode_image(rgba.data(), rgba.size());  // alpha dropped, not composited
  EXPECT_EQ(a.pixels[0], 30);
  EXPECT_EQ(a.pixels[1], 20);
  EXPECT_EQ(a.pixels[2], 10);
  const Bytes grey16 = encode(cv::Mat(4, 5, CV_16UC1, cv::Scalar(257 * 200)), ".png");
  EXPECT_EQ(decode_image(grey16.data(), grey16.size()).pixels, Bytes(4 * 5 * 3, 200));
  const Bytes jgrey = encode(cv::Mat(16, 16, CV_8UC1, cv::Scalar(128)), ".jpg");
  const RgbImage jg = decode_image(jgrey.data(), jgrey.size());
  EXPECT_NEAR(jg.pixels[0], 128, 2);
  const ImageInfo info = probe_image(jgrey.data(), jgrey.size());
  EXPECT_EQ(info.format, ImageFormat::kJpeg);
  EXPECT_EQ(info.width, 16u);
}

TEST(Decode, RejectsEmptyCorruptTruncatedAndOversize) {
  const Bytes png = encode(solid_bgr(64, 48, 1, 2, 3), ".png");
  const Bytes jpg = encode(solid_bgr(64, 48, 1, 2, 3), ".jpg");
  auto kind = [](const Bytes& b, ImageLimits lim = {}) {
    return kind_of([&] { (void)decode_image(b.data(), b.size(), lim); });
  };
  EXPECT_EQ(kind_of([] { (void)decode_image(nullptr, 0); }), ErrorKind::kInvalidArgument);
  EXPECT_EQ(kind(Bytes{}), ErrorKind::kInvalidArgument);
  EXPECT_EQ(kind(Bytes{0x89, 'P'}), ErrorKind::kInvalidArgument);
  const Bytes gif = {'G', 'I', 'F', '8', '9', 'a', 1, 0, 1, 0, 0x80, 0, 0};
  EXPECT_EQ(kind(gif), ErrorKind::kUnsupported);
  EXPECT_EQ(kind(Bytes(100, 0x42)), ErrorKind::kUnsupported);
  // Truncated: header intact, data cut.
  EXPECT_EQ(kind(Bytes(png.begin(), png.begin() + png.size() / 2)), ErrorKind::kInvalidArgument);
  EXPECT_EQ(kind(Bytes(jpg.begin(), jpg.begin() + jpg.size() / 2)), ErrorKind::kInvalidArgument);
  EXPECT_EQ(kind(Bytes(png.begin(), png.begin() + 20)), ErrorKind::kInvalidArgument);
  EXPECT_EQ(kind(Bytes(jpg.begin(), jpg.begin() + 4)), ErrorKind::kInvalidArgument);
  // Corrupt: a flipped byte in the compressed data fails libpng's CRC check.
  Bytes bad = png;
  bad[bad.size() - 20] ^= 0xFF;
  EXPECT_EQ(kind(bad), ErrorKind::kInvalidArgument);
  bad = png;
  std::memcpy(&bad[12], "IHDX", 4);
  EXPECT_EQ(kind(bad), ErrorKind::kInvalidArgument);
  // Zero and gigapixel sizes in the header are refused before any decoding.
  bad = png;
  bad[16] = bad[17] = bad[18] = bad[19] = 0;
  EXPECT_EQ(kind(bad), ErrorKind::kInvalidArgument);
  bad = png;
  bad[17] = 0x01;  // width 65536 + 64
  bad[21] = 0x01;  // height 65536 + 48
  EXPECT_EQ(kind(bad), ErrorKind::kTooLarge);
  Bytes big_jpg = jpg;
  for (std::size_t k = 2; k + 9 < big_jpg.size(); ++k) {
    if (big_jpg[k] == 0xFF && big_jpg[k + 1] == 0xC0) {  // SOF0: FF C0 len(2) P H(2) W(2)
      big_jpg[k + 5] = 0xEA;  // height 0xEA60 = 60000
      big_jpg[k + 6] = 0x60;
      big_jpg[k + 7] = 0xEA;
      big_jpg[k + 8] = 0x60;
      break;
    }
  }
  EXPECT_EQ(kind(big_jpg), ErrorKind::kTooLarge);
  ImageLimits tight;
  tight.max_pixels = 64 * 47;
  EXPECT_EQ(kind(png, tight), ErrorKind::kTooLarge);
  tight = {};
  tight.max_bytes = png.size() - 1;
  EXPECT_EQ(kind(png, tight), ErrorKind::kTooLarge);
  tight = {};
  tight.max_side = 63;
  EXPECT_EQ(kind(jpg, tight), ErrorKind::kTooLarge);
}

TEST(Decode, MutatedFilesNeverCrash) {
  std::mt19937 rng(11);
  cv::Mat img(24, 32, CV_8UC3);
  cv::randu(img, 0, 255);
  for (const Bytes& seed : {encode(img, ".png"), encode(img, ".jpg", 80)}) {
    for (int iter = 0; iter < 400; ++iter) {
      Bytes b = seed;
      const int edits = 1 + static_cast<int>(rng() % 8);
      for (int e = 0; e < edits; ++e) b[rng() % b.size()] = static_cast<std::uint8_t>(rng());
      if (iter % 5 == 0) b.resize(rng() % b.size());
      try {
        const RgbImage out = decode_image(b.data(), b.size());
        ASSERT_EQ(out.pixels.size(), static_cast<std::size_t>(out.width) * out.height * 3);
      } catch (const ModelError&) {
      }
    }
  }
}

TEST(Config, ValidateListsProblems) {
  PreprocessConfig cfg;
  cfg.image_size = 0;
  cfg.std[1] = 0.0f;
  try {
    cfg.validate();
    FAIL() << "expected ModelError";
  } catch (const ModelError& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("image_size"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("std[1]"), std::string::npos);
  }
  const Bytes rgb(12, 0);
  EXPECT_EQ(kind_of([&] { (void)preprocess_rgb(rgb.data(), 2, 2, {}, 5); }),
            ErrorKind::kInvalidArgument);
  EXPECT_EQ(kind_of([&] { (void)preprocess_rgb(nullptr, 2, 2); }), ErrorKind::kInvalidArgument);
  EXPECT_EQ(kind_of([&] { (void)preprocess_rgb(rgb.data(), 0, 2); }), ErrorKind::kInvalidArgument);
}

// --- Reduced-size decoding (decode_image_for_model) --------------------------------------

// A camera-like test frame: smooth gradients, a few hard edges and mild noise, so the
// JPEG has real high-frequency content for the DCT scaling to drop.
cv::Mat camera_like_bgr(int w, int h) {
  cv::Mat img(h, w, CV_8UC3);
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> noise(-6, 6);
  for (int y = 0; y < h; ++y) {
    auto* row = img.ptr<cv::Vec3b>(y);
    for (int x = 0; x < w; ++x) {
      const int band = ((x * 7 / w) + (y * 5 / h)) % 2 ? 60 : 0;
      row[x] = cv::Vec3b(cv::saturate_cast<std::uint8_t>(255 * x / w - band + noise(rng)),
                         cv::saturate_cast<std::uint8_t>(255 * y / h + noise(rng)),
                         cv::saturate_cast<std::uint8_t>(128 + band + noise(rng)));
    }
  }
  return img;
}

TEST(ReducedDecode, FactorKeepsTheShorterSideAtTwiceTheModelInput) {
  const auto jpeg = ImageFormat::kJpeg;
  EXPECT_EQ(kReducedDecodeMultiple, 2);
  // Lite model, N = 64: the shorter side must stay >= 128.
  EXPECT_EQ(reduced_decode_factor(jpeg, 1920, 1080, 64), 8);  // 135
  EXPECT_EQ(reduced_decode_factor(jpeg, 1080, 1920, 64), 8);  // portrait: the same
  EXPECT_EQ(reduced_decode_factor(jpeg, 1280, 720, 64), 4);   // 180 (90 at 1/8)
  EXPECT_EQ(reduced_decode_factor(jpeg, 640, 480, 64), 2);    // 240 (120 at 1/4)
  EXPECT_EQ(reduced_decode_factor(jpeg, 320, 240, 64), 1);    // 120 at 1/2
  EXPECT_EQ(reduced_decode_factor(jpeg, 160, 120, 64), 1);
  EXPECT_EQ(reduced_decode_factor(jpeg, 1100, 1017, 64), 8);  // ceil(1017 / 8) = 128
  EXPECT_EQ(reduced_decode_factor(jpeg, 1100, 1016, 64), 4);  // 1016 / 8 = 127 < 128
  // CLIP ViT-B at 224: 448.
  EXPECT_EQ(reduced_decode_factor(jpeg, 1920, 1080, 224), 2);  // 540
  EXPECT_EQ(reduced_decode_factor(jpeg, 4032, 3024, 224), 4);  // 756
  EXPECT_EQ(reduced_decode_factor(jpeg, 640, 480, 224), 1);
  // No reduced read for PNG; image_size <= 0 is a full decode.
  EXPECT_EQ(reduced_decode_factor(ImageFormat::kPng, 1920, 1080, 64), 1);
  EXPECT_EQ(reduced_decode_factor(jpeg, 1920, 1080, 0), 1);
}

TEST(ReducedDecode, DecodesAtTheReducedSizeAndReportsTheOriginal) {
  const Bytes jpg = encode(camera_like_bgr(1001, 777), ".jpg", 90);
  const ModelImage m = decode_image_for_model(jpg.data(), jpg.size(), 64);
  EXPECT_EQ(m.original.format, ImageFormat::kJpeg);
  EXPECT_EQ(m.original.width, 1001u);
  EXPECT_EQ(m.original.height, 777u);
  EXPECT_EQ(m.factor, 4);  // ceil(777 / 4) = 195 >= 128, ceil(777 / 8) = 98 < 128
  EXPECT_EQ(m.rgb.width, 251);  // ceil(1001 / 4), libjpeg's rounding
  EXPECT_EQ(m.rgb.height, 195);
  EXPECT_EQ(m.rgb.pixels.size(), std::size_t{251} * 195 * 3);
  // PNG and image_size 0: full size, identical to decode_image.
  const Bytes png = encode(camera_like_bgr(700, 500), ".png");
  const ModelImage p = decode_image_for_model(png.data(), png.size(), 64);
  EXPECT_EQ(p.factor, 1);
  EXPECT_EQ(p.rgb.pixels, decode_image(png.data(), png.size()).pixels);
  const ModelImage f = decode_image_for_model(jpg.data(), jpg.size(), 0);
  EXPECT_EQ(f.factor, 1);
  EXPECT_EQ(f.rgb.pixels, decode_image(jpg.data(), jpg.size()).pixels);
}

TEST(ReducedDecode, CloseToFullDecodeThenResize) {
  // 1920x1080 at N = 64 decodes at 1/8 (240x135); 640x480 at 1/2. The model's input
  // differs from full-decode-then-PIL-resize by well under a grey level on average
  // (measured: mean 0.2-0.3, largest 2 grey levels).
  for (const auto& [w, h, factor] : {std::tuple{1920, 1080, 8}, std::tuple{640, 480, 2},
                                     std::tuple{1280, 720, 4}}) {
    SCOPED_TRACE(std::to_string(w) + "x" + std::to_string(h));
    const Bytes jpg = encode(camera_like_bgr(w, h), ".jpg", 90);
    PreprocessConfig cfg;
    cfg.image_size = 64;
    EXPECT_EQ(decode_image_for_model(jpg.data(), jpg.size(), 64).factor, factor);
    const auto reduced = preprocess_image(jpg.data(), jpg.size(), cfg);
    const auto full = preprocess_rgb(decode_image(jpg.data(), jpg.size()), cfg);
    ASSERT_EQ(reduced.size(), full.size());
    double sum = 0, worst = 0;
    const std::size_t plane = reduced.size() / 3;
    for (std::size_t i = 0; i < reduced.size(); ++i) {
      const double grey = std::abs(reduced[i] - full[i]) * kClipStd[i / plane] * 255.0;
      sum += grey;
      worst = std::max(worst, grey);
    }
    const double mean = sum / static_cast<double>(reduced.size());
    EXPECT_LT(mean, 0.75) << "mean |difference| in grey levels";
    EXPECT_LT(worst, 8.0) << "largest |difference| in grey levels";
  }
}

TEST(ReducedDecode, LimitsAreCheckedOnTheOriginalSizeAndTruncationStillFails) {
  const Bytes jpg = encode(camera_like_bgr(1920, 1080), ".jpg", 80);
  ImageLimits lim;
  lim.max_pixels = std::uint64_t{1920} * 1080 - 1;  // the 1/8 decode would be 240x135
  EXPECT_EQ(kind_of([&] { (void)decode_image_for_model(jpg.data(), jpg.size(), 64, lim); }),
            ErrorKind::kTooLarge);
  lim = {};
  lim.max_side = 1919;
  EXPECT_EQ(kind_of([&] { (void)decode_image_for_model(jpg.data(), jpg.size(), 64, lim); }),
            ErrorKind::kTooLarge);
  PreprocessConfig cfg;
  cfg.image_size = 64;
  cfg.limits.max_pixels = std::uint64_t{1920} * 1080 - 1;
  EXPECT_EQ(kind_of([&] { (void)preprocess_image(jpg.data(), jpg.size(), cfg); }),
            ErrorKind::kTooLarge);
  lim = {};
  lim.max_pixels = std::uint64_t{1920} * 1080;
  EXPECT_EQ(decode_image_for_model(jpg.data(), jpg.size(), 64, lim).factor, 8);
  const Bytes cut(jpg.begin(), jpg.begin() + static_cast<std::ptrdiff_t>(jpg.size() / 2));
  EXPECT_EQ(kind_of([&] { (void)decode_image_for_model(cut.data(), cut.size(), 64); }),
            ErrorKind::kInvalidArgument);
}

TEST(ReducedDecode, MutatedLargeJpegsNeverCrash) {
  std::mt19937 rng(13);
  const Bytes seed = encode(camera_like_bgr(512, 384), ".jpg", 80);  // factor 2 at N = 64
  for (int iter = 0; iter < 150; ++iter) {
    Bytes b = seed;
    const int edits = 1 + static_cast<int>(rng() % 8);
    for (int e = 0; e < edits; ++e) b[rng() % b.size()] = static_cast<std::uint8_t>(rng());
    try {
      const ModelImage out = decode_image_for_model(b.data(), b.size(), 64);
      ASSERT_EQ(out.rgb.pixels.size(), static_cast<std::size_t>(out.rgb.width) * out.rgb.height * 3);
    } catch (const ModelError&) {
    }
  }
}

}  // namespace
}  // namespace olivia::model
