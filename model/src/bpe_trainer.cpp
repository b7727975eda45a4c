// Byte-level BPE trainer (see olivia/model/bpe_trainer.hpp).
#include "olivia/model/bpe_trainer.hpp"

#include <algorithm>
#include <fstream>
#include <queue>
#include <system_error>

#include "olivia/base/file_io.hpp"
#include "olivia/model/error.hpp"
#include "utf8.hpp"

namespace olivia::model {
namespace {

using SymbolId = std::int32_t;

std::uint64_t pair_key(SymbolId a, SymbolId b) {
  return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(a)) << 32) |
         static_cast<std::uint32_t>(b);
}
SymbolId key_left(std::uint64_t k) { return static_cast<SymbolId>(k >> 32); }
SymbolId key_right(std::uint64_t k) { return static_cast<SymbolId>(k & 0xFFFFFFFFu); }

struct HeapEntry {
  std::int64_t count;
  std::uint64_t key;
};
// std::priority_queue pops the largest: highest count, then the lowest (left, right) ids.
struct HeapLess {
  bool operator()(const HeapEntry& x, const HeapEntry& y) const {
    if (x.count != y.count) return x.count < y.count;
    return x.key > y.key;
  }
};

}  // namespace

void BpeTrainer::add_text(std::string_view text) {
  for (std::string& piece : clip_pretokenize(clip_clean_text(text))) {
    if (piece == kStartOfText || piece == kEndOfText) continue;
    ++word_counts_[std::move(piece)];
  }
}

void BpeTrainer::add_texts(std::span<const std::string> texts) {
  for (const std::string& t : texts) add_text(t);
}

std::vector<BpeMerge> BpeTrainer::train(const BpeTrainerOptions& options) const {
  if (options.num_merges == 0)
    throw ModelError(ErrorKind::kInvalidArgument, "bpe trainer: num_merges must be positive");
  // Words in a fixed order, so that the result does not depend on hash order.
  std::vector<std::pair<std::string, std::uint64_t>> words(word_counts_.begin(),
                                                            word_counts_.end());
  std::sort(words.begin(), words.end());

  // Symbols: ids 0..255 are the byte characters, 256..511 the same with </w>.
  std::vector<std::string> symbols;
  std::unordered_map<std::string, SymbolId> symbol_ids;
  for (int eow = 0; eow < 2; ++eow) {
    for (int b = 0; b < 256; ++b) {
      std::string s;
      utf8::append(s, clip_byte_to_unicode(static_cast<std::uint8_t>(b)));
      if (eow) s += kEndOfWord;
      symbol_ids.emplace(s, static_cast<SymbolId>(symbols.size()));
      symbols.push_back(std::move(s));
    }
  }

  std::vector<std::vector<SymbolId>> seqs(words.size());
  std::vector<std::int64_t> freq(words.size());
  std::unordered_map<std::uint64_t, std::int64_t> counts;
  std::unordered_map<std::uint64_t, std::vector<std::uint32_t>> where;
  auto note_word = [&where](std::uint64_t k, std::uint32_t w) {
    auto& list = where[k];
    if (list.empty() || list.back() != w) list.push_back(w);
  };
  for (std::size_t w = 0; w < words.size(); ++w) {
    const std::string& raw = words[w].first;
    freq[w] = static_cast<std::int64_t>(words[w].second);
    auto& seq = seqs[w];
    for (std::size_t k = 0; k < raw.size(); ++k)
      seq.push_back(static_cast<SymbolId>(static_cast<std::uint8_t>(raw[k])) +
                    (k + 1 == raw.size() ? 256 : 0));
    for (std::size_t k = 0; k + 1 < seq.size(); ++k) {
      const std::uint64_t key = pair_key(seq[k], seq[k + 1]);
      counts[key] += freq[w];
      note_word(key, static_cast<std::uint32_t>(w));
    }
  }

  std::priority_queue<HeapEntry, std::vector<HeapEntry>, HeapLess> heap;
  for (const auto& [key, c] : counts) heap.push({c, key});

  std::vector<BpeMerge> merges;
  std::vector<std::uint32_t> stamp(words.size(), 0);
  std::uint32_t current = 0;
  std::vector<std::uint64_t> changed;
  std::vector<SymbolId> merged_seq;
  while (merges.size() < options.num_merges && !heap.empty()) {
    const HeapEntry top = heap.top();
    heap.pop();
    auto cit = counts.find(top.key);
    if (cit == counts.end() || cit->second != top.count) continue;  // stale entry
    if (static_cast<std::uint64_t>(top.count) < options.min_frequency) break;
    const SymbolId a = key_left(top.key), b = key_right(top.key);
    const std::string joined = symbols[a] + symbols[b];
    SymbolId merged;
    if (auto sit = symbol_ids.find(joined); sit != symbol_ids.end()) {
      merged = sit->second;
    } else {
      merged = static_cast<SymbolId>(symbols.size());
      symbol_ids.emplace(joined, merged);
      symbols.push_back(joined);
    }
    merges.emplace_back(symbols[a], symbols[b]);

    std::vector<std::uint32_t> affected = std::move(where[top.key]);
    where.erase(top.key);
    ++current;
    changed.clear();
    for (std::uint32_t w : affected) {
      if (stamp[w] == current) continue;
      stamp[w] = current;
      auto& seq = seqs[w];
      const std::int64_t f = freq[w];
      for (std::size_t k = 0; k + 1 < seq.size(); ++k) {
        const std::uint64_t key = pair_key(seq[k], seq[k + 1]);
        counts[key] -= f;
        changed.push_back(key);
      }
      merged_seq.clear();
      for (std::size_t k = 0; k < seq.size();) {
        if (seq[k] == a && k + 1 < seq.size() && seq[k + 1] == b) {
          merged_seq.push_back(merged);
          k += 2;
        } else {
          merged_seq.push_back(seq[k++]);
        }
      }
      seq.swap(merged_seq);
      for (std::size_t k = 0; k + 1 < seq.size(); ++k) {
        const std::uint64_t key = pair_key(seq[k], seq[k + 1]);
        counts[key] += f;
        changed.push_back(key);
        note_word(key, w);
      }
    }
    std::sort(changed.begin(), changed.end());
    changed.erase(std::unique(changed.begin(), changed.end()), changed.end());
    for (std::uint64_t key : changed) {
      auto it = counts.find(key);
      if (it == counts.end()) continue;
      if (it->second <= 0) {
        counts.erase(it);
        where.erase(key);
      } else {
        heap.push({it->second, key});
      }
    }
  }
  return merges;
}

std::vector<BpeMerge> train_bpe(std::span<const std::string> corpus,
                                const BpeTrainerOptions& options) {
  BpeTrainer trainer;
  trainer.add_texts(corpus);
  return trainer.train(options);
}

std::string format_merges(const std::vector<BpeMerge>& merges) {
  std::string out = "#version: 0.2\n";
  for (const auto& [left, right] : merges) {
    out += left;
    out += ' ';
    out += right;
    out += '\n';
  }
  return out;
}

void write_merges_file(const std::filesystem::path& path, const std::vector<BpeMerge>& merges) {
  write_file_atomic(path, format_merges(merges));  // temporary file, fsync, rename
}

}  // namespace olivia::model
