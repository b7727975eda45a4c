// safetensors reader and writer.
#include "olivia/model/safetensors.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "olivia/base/file_io.hpp"
#include "olivia/model/error.hpp"

namespace olivia::model {

namespace {
[[noreturn]] void fail(ErrorKind k, const std::string& label, const std::string& msg) {
  throw ModelError(k, "safetensors " + label + ": " + msg);
}
size_t dtype_size(const std::string& d) {
  if (d == "F32" || d == "I32" || d == "U32") return 4;
  if (d == "F16" || d == "BF16" || d == "I16" || d == "U16") return 2;
  if (d == "F64" || d == "I64" || d == "U64") return 8;
  if (d == "I8" || d == "U8" || d == "BOOL" || d == "F8_E4M3" || d == "F8_E5M2") return 1;
  return 0;
}
}  // namespace

float f16_to_f32(uint16_t h) {
  const uint32_t sign = (h & 0x8000u) << 16;
  uint32_t exp = (h >> 10) & 0x1f;
  uint32_t mant = h & 0x3ffu;
  uint32_t bits;
  if (exp == 0) {
    if (mant == 0) {
      bits = sign;
    } else {  // subnormal: normalise
      exp = 127 - 15 + 1;
      while (!(mant & 0x400u)) {
        mant <<= 1;
        --exp;
      }
      mant &= 0x3ffu;
      bits = sign | (exp << 23) | (mant << 13);
    }
  } else if (exp == 31) {
    bits = sign | 0x7f800000u | (mant << 13);
  } else {
    bits = sign | ((exp + 127 - 15) << 23) | (mant << 13);
  }
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

float bf16_to_f32(uint16_t h) {
  const uint32_t bits = static_cast<uint32_t>(h) << 16;
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

SafetensorsFile SafetensorsFile::load(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(ErrorKind::kIo, path.string(), "cannot open");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) fail(ErrorKind::kIo, path.string(), "read failed");
  return parse(std::move(ss).str(), path.string());
}

SafetensorsFile SafetensorsFile::parse(std::string bytes, const std::string& label) {
  SafetensorsFile f;
  f.label_ = label;
  if (bytes.size() < 8) fail(ErrorKind::kCorrupt, label, "truncated: shorter than the 8-byte header length");
  uint64_t n = 0;
  for (int i = 7; i >= 0; --i) n = (n << 8) | static_cast<unsigned char>(bytes[i]);
  if (n > bytes.size() - 8)
    fail(ErrorKind::kCorrupt, label,
         "truncated: header length " + std::to_string(n) + " exceeds the file (" +
             std::to_string(bytes.size()) + " bytes)");
  nlohmann::json header;
  try {
    header = nlohmann::json::parse(bytes.begin() + 8, bytes.begin() + 8 + static_cast<long>(n));
  } catch (const nlohmann::json::exception& e) {
    fail(ErrorKind::kCorrupt, label, std::string("malformed header JSON: ") + e.what());
  }
  if (!header.is_object()) fail(ErrorKind::kCorrupt, label, "header is not a JSON object");
  f.data_start_ = 8 + n;
  const uint64_t data_size = bytes.size() - f.data_start_;
  for (auto it = header.begin(); it != header.end(); ++it) {
    const std::string& name = it.key();
    const auto& v = it.value();
    if (name == "__metadata__") {
      if (!v.is_object()) fail(ErrorKind::kCorrupt, label, "__metadata__ is not an object");
      for (auto m = v.begin(); m != v.end(); ++m)
        f.metadata_[m.key()] = m.value().is_string() ? m.value().get<std::string>() : m.value().dump();
      continue;
    }
    TensorInfo ti;
    try {
      ti.dtype = v.at("dtype").get<std::string>();
      // get<> would convert a float such as 1e30 to an integer, which is undefined.
      for (const auto& d : v.at("shape"))
        if (!d.is_number_integer()) throw std::runtime_error("shape entries must be integers");
      for (const auto& o : v.at("data_offsets"))
        if (!o.is_number_unsigned()) throw std::runtime_error("data_offsets must be non-negative integers");
      ti.shape = v.at("shape").get<std::vector<int64_t>>();
      const auto off = v.at("data_offsets").get<std::vector<uint64_t>>();
      if (off.size() != 2) throw std::runtime_error("data_offsets must have 2 entries");
      ti.begin = off[0];
      ti.end = off[1];
    } catch (const std::exception& e) {
      fail(ErrorKind::kCorrupt, label, "tensor '" + name + "': bad header entry (" + e.what() + ")");
    }
    // The product of the non-zero dimensions must fit in int64 (Param's matrix shape),
    // so the element count never wraps (a wrapped count of 0 passed the size check).
    uint64_t extent = 1;
    bool empty = false;
    for (int64_t d : ti.shape) {
      if (d < 0) fail(ErrorKind::kCorrupt, label, "tensor '" + name + "': negative dimension");
      if (d == 0) {
        empty = true;
        continue;
      }
      if (extent > static_cast<uint64_t>(INT64_MAX) / static_cast<uint64_t>(d))
        fail(ErrorKind::kCorrupt, label, "tensor '" + name + "': shape " + shape_string(ti.shape) + " is too large");
      extent *= static_cast<uint64_t>(d);
    }
    const uint64_t numel = empty ? 0 : extent;
    if (ti.begin > ti.end || ti.end > data_size)
      fail(ErrorKind::kCorrupt, label,
           "tensor '" + name + "': data offsets [" + std::to_string(ti.begin) + ", " +
               std::to_string(ti.end) + ") out of range (data section is " +
               std::to_string(data_size) + " bytes; truncated file?)");
    const size_t es = dtype_size(ti.dtype);
    const uint64_t nbytes = ti.end - ti.begin;
    if (es != 0 && (nbytes % es != 0 || numel != nbytes / es))
      fail(ErrorKind::kCorrupt, label,
           "tensor '" + name + "': " + std::to_string(ti.end - ti.begin) + " bytes for shape " +
               shape_string(ti.shape) + " of " + ti.dtype);
    f.tensors_[name] = std::move(ti);
  }
  f.bytes_ = std::move(bytes);
  return f;
}

bool SafetensorsFile::contains(const std::string& name) const { return tensors_.count(name) > 0; }

std::vector<std::string> SafetensorsFile::names() const {
  std::vector<std::string> out;
  for (const auto& [k, v] : tensors_) out.push_back(k);
  return out;
}

const TensorInfo& SafetensorsFile::info(const std::string& name) const {
  auto it = tensors_.find(name);
  if (it == tensors_.end()) fail(ErrorKind::kNotFound, label_, "missing tensor '" + name + "'");
  return it->second;
}

std::vector<float> SafetensorsFile::read_floats(const std::string& name) const {
  const TensorInfo& ti = info(name);
  const char* p = bytes_.data() + data_start_ + ti.begin;
  const size_t nbytes = ti.end - ti.begin;
  std::vector<float> out;
  if (ti.dtype == "F32") {
    out.resize(nbytes / 4);
    if (nbytes > 0) std::memcpy(out.data(), p, nbytes);  // an empty vector's data() may be null
  } else if (ti.dtype == "F16" || ti.dtype == "BF16") {
    out.resize(nbytes / 2);
    const bool half = ti.dtype == "F16";
    for (size_t i = 0; i < out.size(); ++i) {
      uint16_t h;
      std::memcpy(&h, p + 2 * i, 2);
      out[i] = half ? f16_to_f32(h) : bf16_to_f32(h);
    }
  } else {
    fail(ErrorKind::kUnsupported, label_,
         "tensor '" + name + "' has dtype " + ti.dtype + " (expected F32, F16 or BF16)");
  }
  return out;
}

void SafetensorsFile::read_into(const std::string& name, Param& p) const {
  const TensorInfo& ti = info(name);
  // The data first: an unsupported dtype is refused before its (unchecked) shape is
  // allocated; for the others the shape was checked against the data's size.
  std::vector<float> v = read_floats(name);
  const bool adopt = p.shape.empty() && p.value.size() == 0;
  const bool both_scalar = p.shape.size() <= 1 && ti.shape.size() <= 1 && p.value.size() == 1 &&
                           (ti.shape.empty() || ti.shape[0] == 1);
  if (adopt) {
    p.reset(ti.shape);
  } else if (p.shape != ti.shape && !both_scalar) {
    fail(ErrorKind::kInvalidArgument, label_,
         "tensor '" + name + "' has shape " + shape_string(ti.shape) + ", expected " +
             shape_string(p.shape));
  }
  if (static_cast<Eigen::Index>(v.size()) != p.value.size())
    fail(ErrorKind::kInvalidArgument, label_, "tensor '" + name + "': element count mismatch");
  // A NaN or infinity in a weight only ever propagates into every output: such a file
  // is refused here, for every reader (serving, activation, training), naming the culprit.
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      fail(ErrorKind::kCorrupt, label_,
           "tensor '" + name + "' holds a non-finite value (" + std::to_string(v[i]) + ") at element " +
               std::to_string(i));
    }
  }
  std::copy(v.begin(), v.end(), p.value.data());
  p.zero_grad();
}

std::vector<std::string> SafetensorsFile::read_all(const ParamList& params, bool allow_missing) const {
  std::vector<std::string> missing;
  for (const auto& np : params) {
    if (!contains(np.name)) {
      if (!allow_missing) fail(ErrorKind::kNotFound, label_, "missing tensor '" + np.name + "'");
      missing.push_back(np.name);
      continue;
    }
    read_into(np.name, *np.param);
  }
  return missing;
}

std::string serialize_safetensors(const ParamList& params,
                                  const std::map<std::string, std::string>& metadata) {
  nlohmann::json header = nlohmann::json::object();
  if (!metadata.empty()) header["__metadata__"] = metadata;
  uint64_t off = 0;
  for (const auto& np : params) {
    if (header.contains(np.name))
      throw ModelError(ErrorKind::kInvalidArgument, "safetensors: duplicate tensor '" + np.name + "'");
    const uint64_t nb = static_cast<uint64_t>(np.param->value.size()) * 4;
    header[np.name] = {{"dtype", "F32"}, {"shape", np.param->shape}, {"data_offsets", {off, off + nb}}};
    off += nb;
  }
  std::string h = header.dump();
  while ((h.size() + 8) % 8 != 0) h.push_back(' ');  // align the data to 8 bytes
  std::string out;
  out.reserve(8 + h.size() + off);
  uint64_t n = h.size();
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<char>((n >> (8 * i)) & 0xff));
  out += h;
  for (const auto& np : params)
    out.append(reinterpret_cast<const char*>(np.param->value.data()),
               static_cast<size_t>(np.param->value.size()) * 4);
  return out;
}

void write_safetensors(const std::filesystem::path& path, const ParamList& params,
                       const std::map<std::string, std::string>& metadata) {
  write_file_atomic(path, serialize_safetensors(params, metadata));  // temporary file, fsync, rename
}

}  // namespace olivia::model
