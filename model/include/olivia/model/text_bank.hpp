// The text bank D_T (paper IV-A/IV-E): captions with their L2-normalised text
// embeddings E_T, searched by exact cosine similarity. An immutable TextBank may
// be searched from many threads at once; add() is not thread-safe (build a new
// bank and swap it, as the daemon does).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "olivia/model/tensor.hpp"

namespace olivia::model {

class TextBank {
 public:
  TextBank() = default;
  // An empty bank of embedding width `dim`.
  explicit TextBank(int dim) : dim_(dim) {}
  // Adds one caption; `embedding` (1, D) is L2-normalised here. The first add of a
  // bank built with the default constructor fixes D. Throws ModelError on a width
  // mismatch or a zero / non-finite embedding.
  void add(std::string caption, const RowVec& embedding);
  // Adds every row of `embeddings` (N, D) with captions[i].
  void add_all(const std::vector<std::string>& captions, const Mat& embeddings);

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
  RowVec embedding(std::size_t i) const;  // (1, D), normalised
  const Mat& embeddings() const { return rows_; }  // (N, D)

 private:
  int dim_ = 0;
  std::vector<std::string> captions_;
  Mat rows_;
};

}  // namespace olivia::model
