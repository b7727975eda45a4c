// What lidar_io.cpp and lidar_pcd.cpp share (private to olivia_model).
#pragma once

#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>

#include "olivia/model/error.hpp"

namespace olivia::model::lidar_detail {

[[noreturn]] inline void fail(ErrorKind kind, const std::string& message) { throw ModelError(kind, message); }

// A FLOAT64 coordinate as float32: out of float's range is infinite (not finite, so
// skipped or refused like a NaN), never an out-of-range conversion.
inline float to_f32(double v) {
  constexpr double kMax = std::numeric_limits<float>::max();
  if (v > kMax) return std::numeric_limits<float>::infinity();
  if (v < -kMax) return -std::numeric_limits<float>::infinity();
  return static_cast<float>(v);
}

inline std::string read_bytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(ErrorKind::kIo, "lidar: cannot open " + path.string());
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) fail(ErrorKind::kIo, "lidar: cannot read " + path.string());
  return std::move(ss).str();
}

}  // namespace olivia::model::lidar_detail
