// Fuzzes safetensors parsing of olivia_model (safetensors.hpp): SafetensorsFile::parse
// on arbitrary bytes, then every tensor read back as floats and through read_into.
// olivia::Error (a ModelError naming the file and tensor) is the expected rejection;
// any other exception escapes and libFuzzer reports it, as it does a crash or a
// sanitizer finding.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "olivia/model/error.hpp"
#include "olivia/model/safetensors.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::string bytes(reinterpret_cast<const char*>(data), size);
  olivia::model::SafetensorsFile file;
  try {
    file = olivia::model::SafetensorsFile::parse(std::move(bytes), "fuzz.safetensors");
  } catch (const olivia::Error&) {
    return 0;
  }
  (void)file.metadata();
  for (const auto& name : file.names()) {
    if (!file.contains(name)) std::abort();
    const auto& info = file.info(name);
    if (info.begin > info.end) std::abort();
    try {
      const auto v = file.read_floats(name);
      std::uint64_t count = 1;
      for (auto d : info.shape) count *= static_cast<std::uint64_t>(d);
      if (v.size() != count) std::abort();
    } catch (const olivia::Error&) {
    }
    try {
      olivia::model::Param p;
      file.read_into(name, p);
    } catch (const olivia::Error&) {
    }
  }
  return 0;
}
