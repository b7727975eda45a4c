// CLIP-compatible byte-level BPE tokenizer (see olivia/model/tokenizer.hpp).
#include "olivia/model/tokenizer.hpp"

#include <array>
#include <fstream>
#include <functional>
#include <limits>
#include <mutex>
#include <sstream>
#include <unordered_map>

#include "olivia/model/error.hpp"
#include "utf8.hpp"

namespace olivia::model {
namespace {

constexpr std::size_t kCacheShards = 16;
constexpr std::size_t kMaxCachedTokenBytes = 128;

struct MergeRule {
  std::int32_t rank;
  std::int32_t merged;  // id of left+right
};

std::uint64_t pair_key(std::int32_t a, std::int32_t b) {
  return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(a)) << 32) |
         static_cast<std::uint32_t>(b);
}

}  // namespace

struct Tokenizer::Impl {
  std::vector<std::string> vocab;                         // id -> entry
  std::unordered_map<std::string, std::int32_t> encoder;  // entry -> id (last one wins)
  std::unordered_map<std::uint64_t, MergeRule> ranks;     // (left id, right id) -> rule
  std::array<std::int32_t, 256> byte_id{};                // byte -> id of its character
  std::array<std::int32_t, 256> byte_eow_id{};            // byte -> id of character + </w>
  std::unordered_map<char32_t, std::uint8_t> byte_decoder;
  std::size_t merge_count = 0;
  std::int32_t sot = 0, eot = 0;

  struct Shard {
    std::mutex mu;
    std::unordered_map<std::string, std::vector<std::int32_t>> map;
  };
  std::size_t shard_capacity = 0;
  mutable std::array<Shard, kCacheShards> cache;

  // BPE of one pre-token given as raw bytes; appends ids to `out`.
  void bpe(std::string_view raw, std::vector<std::int32_t>& out) const;
  void bpe_uncached(std::string_view raw, std::vector<std::int32_t>& word) const;
};

void Tokenizer::Impl::bpe_uncached(std::string_view raw, std::vector<std::int32_t>& word) const {
  word.clear();
  for (std::size_t k = 0; k < raw.size(); ++k) {
    const auto b = static_cast<std::uint8_t>(raw[k]);
    word.push_back(k + 1 == raw.size() ? byte_eow_id[b] : byte_id[b]);
  }
  std::vector<std::int32_t> next;
  next.reserve(word.size());
  while (word.size() > 1) {
    // The adjacent pair with the lowest merge rank (CLIP: min over get_pairs(word)).
    std::int32_t best_rank = std::numeric_limits<std::int32_t>::max();
    std::int32_t first = -1, second = -1, merged = -1;
    for (std::size_t k = 0; k + 1 < word.size(); ++k) {
      auto it = ranks.find(pair_key(word[k], word[k + 1]));
      if (it != ranks.end() && it->second.rank < best_rank) {
        best_rank = it->second.rank;
        first = word[k];
        second = word[k + 1];
        merged = it->second.merged;
      }
    }
    if (merged < 0) break;
    // Merge every occurrence, left to right, without overlap.
    next.clear();
    for (std::size_t k = 0; k < word.size();) {
      if (word[k] == first && k + 1 < word.size() && word[k + 1] == second) {
        next.push_back(merged);
        k += 2;
      } else {
        next.push_back(word[k]);
        ++k;
      }
    }
    word.swap(next);
  }
}

void Tokenizer::Impl::bpe(std::string_view raw, std::vector<std::int32_t>& out) const {
  if (raw.empty()) return;
  if (raw == kStartOfText) {
    out.push_back(sot);
    return;
  }
  if (raw == kEndOfText) {
    out.push_back(eot);
    return;
  }
  const bool cacheable = shard_capacity > 0 && raw.size() <= kMaxCachedTokenBytes;
  Shard* shard = nullptr;
  if (cacheable) {
    shard = &cache[std::hash<std::string_view>{}(raw) % kCacheShards];
    std::lock_guard<std::mutex> lock(shard->mu);
    auto it = shard->map.find(std::string(raw));
    if (it != shard->map.end()) {
      out.insert(out.end(), it->second.begin(), it->second.end());
      return;
    }
  }
  std::vector<std::int32_t> word;
  bpe_uncached(raw, word);
  out.insert(out.end(), word.begin(), word.end());
  if (cacheable) {
    std::lock_guard<std::mutex> lock(shard->mu);
    if (shard->map.size() >= shard_capacity) shard->map.clear();
    shard->map.emplace(std::string(raw), std::move(word));
  }
}

Tokenizer::Tokenizer(const std::vector<BpeMerge>& merges, const TokenizerOptions& options)
    : impl_(std::make_shared<Impl>()) {
  Impl& m = *impl_;
  // CLIP's vocab order: bytes_to_unicode().values() in its insertion order, i.e. the
  // printable bytes first, then the others.
  std::vector<std::uint8_t> order;
  for (int v = 0; v < 256; ++v)
    if (clip_byte_to_unicode(static_cast<std::uint8_t>(v)) == static_cast<char32_t>(v))
      order.push_back(static_cast<std::uint8_t>(v));
  for (int v = 0; v < 256; ++v)
    if (clip_byte_to_unicode(static_cast<std::uint8_t>(v)) != static_cast<char32_t>(v))
      order.push_back(static_cast<std::uint8_t>(v));
  const std::size_t n_merges = std::min(merges.size(), options.max_merges);
  m.vocab.reserve(512 + n_merges + 2);
  for (std::uint8_t b : order) {
    std::string s;
    utf8::append(s, clip_byte_to_unicode(b));
    m.vocab.push_back(s);
    m.byte_decoder[clip_byte_to_unicode(b)] = b;
  }
  for (std::size_t k = 0; k < 256; ++k) m.vocab.push_back(m.vocab[k] + std::string(kEndOfWord));
  for (std::size_t k = 0; k < n_merges; ++k) m.vocab.push_back(merges[k].first + merges[k].second);
  m.vocab.emplace_back(kStartOfText);
  m.vocab.emplace_back(kEndOfText);
  if (m.vocab.size() > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max()))
    throw ModelError(ErrorKind::kInvalidArgument, "tokenizer: too many merges");
  for (std::size_t id = 0; id < m.vocab.size(); ++id)
    m.encoder[m.vocab[id]] = static_cast<std::int32_t>(id);
  for (std::size_t k = 0; k < 256; ++k) {
    m.byte_id[order[k]] = m.encoder.at(m.vocab[k]);
    m.byte_eow_id[order[k]] = m.encoder.at(m.vocab[256 + k]);
  }
  m.ranks.reserve(n_merges);
  for (std::size_t k = 0; k < n_merges; ++k) {
    const auto& [left, right] = merges[k];
    auto a = m.encoder.find(left), b = m.encoder.find(right);
    if (left.empty() || right.empty() || a == m.encoder.end() || b == m.encoder.end())
      throw ModelError(ErrorKind::kCorrupt, "tokenizer: merge " + std::to_string(k + 1) + " (\"" +
                                                left + " " + right +
                                                "\") joins a symbol that is not in the vocabulary");
    // dict(zip(merges, range(...))): a repeated pair keeps its last rank.
    m.ranks[pair_key(a->second, b->second)] =
        MergeRule{static_cast<std::int32_t>(k), m.encoder.at(left + right)};
  }
  m.merge_count = n_merges;
  m.sot = m.encoder.at(std::string(kStartOfText));
  m.eot = m.encoder.at(std::string(kEndOfText));
  m.shard_capacity = (options.cache_capacity + kCacheShards - 1) / kCacheShards;
}

Tokenizer Tokenizer::from_merges_text(std::string_view text, const TokenizerOptions& options) {
  if (text.size() >= 2 && static_cast<unsigned char>(text[0]) == 0x1F &&
      static_cast<unsigned char>(text[1]) == 0x8B)
    throw ModelError(ErrorKind::kUnsupported,
                     "tokenizer: the merges file is gzip-compressed; decompress it first");
  std::vector<BpeMerge> merges;
  std::size_t line_no = 0;
  std::size_t pos = 0;
  while (pos <= text.size() && merges.size() < options.max_merges) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line_no == 1 || line.empty()) continue;  // header ("#version: 0.2"), blank lines
    const std::size_t sp = line.find(' ');
    if (sp == std::string_view::npos || sp == 0 || sp + 1 >= line.size() ||
        line.find(' ', sp + 1) != std::string_view::npos)
      throw ModelError(ErrorKind::kCorrupt, "tokenizer: merges line " + std::to_string(line_no) +
                                                " is not two symbols separated by one space");
    merges.emplace_back(std::string(line.substr(0, sp)), std::string(line.substr(sp + 1)));
  }
  if (line_no == 0 || text.empty())
    throw ModelError(ErrorKind::kCorrupt, "tokenizer: the merges file is empty");
  return Tokenizer(merges, options);
}

Tokenizer Tokenizer::from_file(const std::filesystem::path& merges_path,
                               const TokenizerOptions& options) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(merges_path, ec))
    throw ModelError(ErrorKind::kNotFound, "tokenizer: no merges file at " + merges_path.string());
  std::ifstream in(merges_path, std::ios::binary);
  std::ostringstream buf;
  buf << in.rdbuf();
  if (!in && !in.eof())
    throw ModelError(ErrorKind::kIo, "tokenizer: cannot read " + merges_path.string());
  try {
    return from_merges_text(buf.str(), options);
  } catch (const ModelError& e) {
    throw ModelError(e.kind(), std::string(e.what()) + " in " + merges_path.string());
  }
}

std::size_t Tokenizer::vocab_size() const { return impl_->vocab.size(); }
std::size_t Tokenizer::merge_count() const { return impl_->merge_count; }
std::int32_t Tokenizer::sot_id() const { return impl_->sot; }
std::int32_t Tokenizer::eot_id() const { return impl_->eot; }

const std::string& Tokenizer::token(std::int32_t id) const {
  if (id < 0 || static_cast<std::size_t>(id) >= impl_->vocab.size())
    throw ModelError(ErrorKind::kInvalidArgument,
                     "tokenizer: token id " + std::to_string(id) + " is outside the vocabulary of " +
                         std::to_string(impl_->vocab.size()));
  return impl_->vocab[static_cast<std::size_t>(id)];
}

std::optional<std::int32_t> Tokenizer::token_id(std::string_view vocab_entry) const {
  auto it = impl_->encoder.find(std::string(vocab_entry));
  if (it == impl_->encoder.end()) return std::nullopt;
  return it->second;
}

std::vector<std::int32_t> Tokenizer::encode_limited(std::string_view text,
                                                    std::size_t limit) const {
  std::vector<std::int32_t> ids;
  for (const std::string& piece : clip_pretokenize(clip_clean_text(text))) {
    if (ids.size() >= limit) break;
    impl_->bpe(piece, ids);
  }
  return ids;
}

std::vector<std::int32_t> Tokenizer::encode(std::string_view text) const {
  return encode_limited(text, std::numeric_limits<std::size_t>::max());
}

std::string Tokenizer::decode(std::span<const std::int32_t> ids) const {
  std::string joined;
  for (std::int32_t id : ids) joined += token(id);
  std::string bytes;
  bytes.reserve(joined.size());
  for (char32_t c : utf8::decode(joined)) {
    auto it = impl_->byte_decoder.find(c);
    // Every vocabulary character is in the byte alphabet; be defensive anyway.
    if (it != impl_->byte_decoder.end()) bytes.push_back(static_cast<char>(it->second));
  }
  const std::string text = utf8::encode(utf8::decode(bytes));  // errors="replace"
  std::string out;
  out.reserve(text.size());
  for (std::size_t k = 0; k < text.size();) {
    if (text.compare(k, kEndOfWord.size(), kEndOfWord) == 0) {
      out.push_back(' ');
      k += kEndOfWord.size();
    } else {
      out.push_back(text[k++]);
    }
  }
  return out;
}

std::vector<std::int32_t> Tokenizer::token_row(std::string_view text, std::size_t context_length) const {
  if (context_length < 2)
    throw ModelError(ErrorKind::kInvalidArgument,
                     "tokenizer: context_length must be at least 2 (got " +
                         std::to_string(context_length) + ")");
  // Pieces past the context are cut anyway, so stop encoding once it is full.
  const std::vector<std::int32_t> body = encode_limited(text, context_length);
  // CLIP: tokens = tokens[:context_length]; tokens[-1] = eot. When it fits, eot follows.
  const std::size_t n = std::min(body.size(), context_length - 2);
  std::vector<std::int32_t> row;
  row.reserve(n + 2);
  row.push_back(impl_->sot);
  row.insert(row.end(), body.begin(), body.begin() + static_cast<std::ptrdiff_t>(n));
  row.push_back(impl_->eot);
  return row;
}

std::vector<std::int32_t> Tokenizer::tokenize(std::string_view text,
                                              std::size_t context_length) const {
  std::vector<std::int32_t> out = token_row(text, context_length);
  out.resize(context_length, 0);  // zero padding after the end token
  return out;
}

std::vector<std::int32_t> Tokenizer::tokenize_batch(std::span<const std::string> texts,
                                                    std::size_t context_length) const {
  std::vector<std::int32_t> out;
  out.reserve(texts.size() * context_length);
  for (const std::string& t : texts) {
    std::vector<std::int32_t> row = tokenize(t, context_length);
    out.insert(out.end(), row.begin(), row.end());
  }
  return out;
}

}  // namespace olivia::model
