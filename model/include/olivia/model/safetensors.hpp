// safetensors I/O (https://huggingface.co/docs/safetensors): 8-byte little-endian
// header length, JSON header {name: {dtype, shape, data_offsets}, "__metadata__"},
// then the data. Writes F32; reads F32, F16 and BF16 (converted to F32).
// Every error is a ModelError that names the file and the tensor.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "olivia/model/tensor.hpp"

namespace olivia::model {

struct TensorInfo {
  std::string dtype;  // "F32", "F16", "BF16", ...
  std::vector<int64_t> shape;
  uint64_t begin = 0, end = 0;  // byte offsets into the data section
};

class SafetensorsFile {
 public:
  // Reads and validates the whole file (header JSON, offsets within the data).
  // ErrorKind::kIo when it cannot be read, kCorrupt when malformed or truncated.
  static SafetensorsFile load(const std::filesystem::path& path);
  static SafetensorsFile parse(std::string bytes, const std::string& label);

  bool contains(const std::string& name) const;
  std::vector<std::string> names() const;  // sorted
  const TensorInfo& info(const std::string& name) const;  // kNotFound when absent
  const std::map<std::string, std::string>& metadata() const { return metadata_; }
  // The tensor as floats (row-major), any supported dtype; kUnsupported for others.
  std::vector<float> read_floats(const std::string& name) const;
  // Reads `name` into p: p.shape must equal the file's shape (kInvalidArgument
  // naming the tensor otherwise). An empty p.shape adopts the file's shape.
  void read_into(const std::string& name, Param& p) const;
  // Reads every entry of params whose name is present; throws on the first
  // missing one unless allow_missing. Returns the names that were missing.
  std::vector<std::string> read_all(const ParamList& params, bool allow_missing = false) const;

 private:
  std::string label_;
  std::string bytes_;
  uint64_t data_start_ = 0;
  std::map<std::string, TensorInfo> tensors_;
  std::map<std::string, std::string> metadata_;
};

// Writes every param as F32 (names must be unique), atomically enough for a
// single writer: to `path`.tmp, then renamed.
void write_safetensors(const std::filesystem::path& path, const ParamList& params,
                       const std::map<std::string, std::string>& metadata = {});
// Serialises to bytes (used by write_safetensors and tests).
std::string serialize_safetensors(const ParamList& params,
                                  const std::map<std::string, std::string>& metadata = {});

// IEEE half and bfloat16 to float.
float f16_to_f32(uint16_t h);
float bf16_to_f32(uint16_t h);

}  // namespace olivia::model
