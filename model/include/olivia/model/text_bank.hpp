// The text bank D_T (paper IV-A/IV-E): captions with their L2-normalised text
// embeddings E_T, searched by exact cosine similarity. An immutable TextBank may
// be searched from many threads at once; add() is not thread-safe (build a new
// bank and swap it, as the daemon does). Each row may carry metadata: the key its
// owner stores it under and the caption record it came from (the daemon's
// bank_entries.id and captions.id; a seed caption has none).
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "olivia/model/tensor.hpp"

namespace olivia::model {

// What a bank row is besides its caption and embedding (the model never reads it).
struct BankRowMeta {
  std::int64_t entry_id = 0;               // the owner's key of the row (0: none)
  std::optional<std::int64_t> caption_id;  // the caption record; nullopt: a seed caption
};

class TextBank {
 public:
  TextBank() = default;
  // An empty bank of embedding width `dim`.
  explicit TextBank(int dim) : dim_(dim) {}
  // Adds one caption; `embedding` (1, D) is L2-normalised here. The first add of a
  // bank built with the default constructor fixes D. Throws ModelError on a width
  // mismatch or a zero / non-finite embedding.
  void add(std::string caption, const RowVec& embedding, BankRowMeta meta = {});
  // Adds every row of `embeddings` (N, D) with captions[i] (and metas[i]; metas empty:
  // no metadata).
  void add_all(const std::vector<std::string>& captions, const Mat& embeddings,
               const std::vector<BankRowMeta>& metas = {});
  // A copy without the rows `drop` is true for; the kept rows bit for bit, in order.
  TextBank without(const std::function<bool(const BankRowMeta&)>& drop) const;

  struct Hit {
    int index = -1;
    float score = 0;  // cosine similarity
  };
  // The k best rows by cosine similarity to `query` (1, D) (normalised here),
  // best first; ties by lower index. Fewer when the bank is smaller; empty bank: {}.
  std::vector<Hit> top_k(const RowVec& query, int k) const;

  std::size_t size() const { return captions_.size(); }
  bool empty() const { return captions_.empty(); }
  int dim() const { return dim_; }
  const std::string& caption(std::size_t i) const { return captions_.at(i); }
  const std::vector<std::string>& captions() const { return captions_; }
  const BankRowMeta& meta(std::size_t i) const { return metas_.at(i); }
  RowVec embedding(std::size_t i) const;  // (1, D), normalised
  const Mat& embeddings() const { return rows_; }  // (N, D)

 private:
  int dim_ = 0;
  std::vector<std::string> captions_;
  std::vector<BankRowMeta> metas_;
  Mat rows_;
};

}  // namespace olivia::model
