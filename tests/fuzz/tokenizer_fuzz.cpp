// Fuzzes the CLIP BPE tokenizer of olivia_model (tokenizer.hpp) on arbitrary bytes,
// valid or invalid UTF-8, with the committed default model's merges
// (model/default/merges.txt, loaded as Pipeline::load does). encode() and tokenize()
// never throw; every id is inside the vocabulary and decodes; a tokenizer without the
// BPE cache gives the same ids as the cached one. Any exception escapes and libFuzzer
// reports it, as it does a crash or a sanitizer finding.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <span>
#include <string_view>

#include "olivia/model/tokenizer.hpp"

namespace {
namespace m = olivia::model;

const m::Tokenizer& cached() {
  static const m::Tokenizer t = m::Tokenizer::from_file(OLIVIA_DEFAULT_MODEL_DIR "/merges.txt");
  return t;
}

const m::Tokenizer& uncached() {
  static const m::Tokenizer t = [] {
    m::TokenizerOptions o;
    o.cache_capacity = 0;
    return m::Tokenizer::from_file(OLIVIA_DEFAULT_MODEL_DIR "/merges.txt", o);
  }();
  return t;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const auto& tok = cached();
  const auto ids = tok.encode(text);
  const auto vocab = static_cast<std::int32_t>(tok.vocab_size());
  for (auto id : ids) {
    if (id < 0 || id >= vocab) std::abort();
  }
  if (uncached().encode(text) != ids) std::abort();
  (void)tok.decode(std::span<const std::int32_t>(ids));

  const auto row = tok.tokenize(text, 77);
  if (row.size() != 77 || row[0] != tok.sot_id()) std::abort();

  (void)m::clip_pretokenize(m::clip_clean_text(text));
  return 0;
}
