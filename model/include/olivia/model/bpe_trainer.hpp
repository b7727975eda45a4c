// Byte-level BPE trainer: builds a small CLIP-format merges file from a caption corpus,
// for the lite text encoder (the tokenizer is CLIP's; see olivia/model/tokenizer.hpp).
//
// Words are what the tokenizer sees: clip_clean_text, then clip_pretokenize, then the
// byte-level alphabet with "</w>" on each word's last symbol; the special tokens are
// skipped. Training is classic BPE (Sennrich et al. 2016): repeatedly join the adjacent
// pair with the highest count, weighted by word frequency, in every word. Ties go to the
// pair whose symbols were created first (lower symbol ids), so the result is a pure
// function of the corpus multiset and the options (not of thread count or hash order).
// Applying the merges by rank (as the tokenizer does) reproduces the training
// segmentation of every training word.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "olivia/model/tokenizer.hpp"

namespace olivia::model {

struct BpeTrainerOptions {
  std::size_t num_merges = 4000;  // upper bound; vocab = 512 + merges + 2
  std::uint64_t min_frequency = 2;  // stop when the best pair occurs fewer times
};

class BpeTrainer {
 public:
  // Adds one caption (any bytes; cleaned as the tokenizer cleans it).
  void add_text(std::string_view text);
  void add_texts(std::span<const std::string> texts);
  std::size_t distinct_words() const { return word_counts_.size(); }
  // Throws ModelError kInvalidArgument when num_merges is 0.
  std::vector<BpeMerge> train(const BpeTrainerOptions& options = {}) const;

 private:
  std::unordered_map<std::string, std::uint64_t> word_counts_;  // raw bytes of a pre-token
};

std::vector<BpeMerge> train_bpe(std::span<const std::string> corpus,
                                const BpeTrainerOptions& options = {});

// CLIP's format: "#version: 0.2" then one "left right" line per merge.
std::string format_merges(const std::vector<BpeMerge>& merges);
// Writes format_merges(merges) to path (via a temporary file and rename).
// Throws ModelError kIo on failure.
void write_merges_file(const std::filesystem::path& path, const std::vector<BpeMerge>& merges);

}  // namespace olivia::model
