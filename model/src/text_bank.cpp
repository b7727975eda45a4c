// The text bank D_T: exact cosine top-k over L2-normalised E_T rows.
#include "olivia/model/text_bank.hpp"

#include <algorithm>
#include <cmath>

#include "olivia/model/error.hpp"

namespace olivia::model {
namespace {
RowVec normalised(const RowVec& e) {
  const float n = e.norm();
  if (!std::isfinite(n) || n <= 0)
    throw ModelError(ErrorKind::kInvalidArgument, "text bank: zero or non-finite embedding");
  return e / n;
}
}  // namespace

void TextBank::add(std::string caption, const RowVec& embedding, BankRowMeta meta) {
  if (dim_ == 0) dim_ = static_cast<int>(embedding.size());
  if (embedding.size() != dim_)
    throw ModelError(ErrorKind::kInvalidArgument, "text bank: embedding width " +
                                                      std::to_string(embedding.size()) + " != " +
                                                      std::to_string(dim_));
  const RowVec e = normalised(embedding);
  rows_.conservativeResize(rows_.rows() + 1, dim_);
  rows_.row(rows_.rows() - 1) = e;
  captions_.push_back(std::move(caption));
  metas_.push_back(meta);
}

void TextBank::add_all(const std::vector<std::string>& captions, const Mat& embeddings,
                       const std::vector<BankRowMeta>& metas) {
  if (static_cast<Eigen::Index>(captions.size()) != embeddings.rows())
    throw ModelError(ErrorKind::kInvalidArgument, "text bank: captions and embeddings differ in count");
  if (!metas.empty() && metas.size() != captions.size())
    throw ModelError(ErrorKind::kInvalidArgument, "text bank: captions and row metadata differ in count");
  if (dim_ == 0 && embeddings.rows() > 0) dim_ = static_cast<int>(embeddings.cols());
  if (embeddings.rows() > 0 && embeddings.cols() != dim_)
    throw ModelError(ErrorKind::kInvalidArgument, "text bank: embedding width mismatch");
  Mat add(embeddings.rows(), dim_);
  for (Eigen::Index i = 0; i < embeddings.rows(); ++i) add.row(i) = normalised(embeddings.row(i));
  Mat rows(rows_.rows() + add.rows(), dim_);
  rows << rows_, add;
  rows_ = std::move(rows);
  captions_.insert(captions_.end(), captions.begin(), captions.end());
  if (metas.empty()) metas_.resize(captions_.size());
  else metas_.insert(metas_.end(), metas.begin(), metas.end());
}

TextBank TextBank::without(const std::function<bool(const BankRowMeta&)>& drop) const {
  TextBank out(dim_);
  std::vector<Eigen::Index> keep;
  for (std::size_t i = 0; i < captions_.size(); ++i) {
    if (drop(metas_[i])) continue;
    keep.push_back(static_cast<Eigen::Index>(i));
    out.captions_.push_back(captions_[i]);
    out.metas_.push_back(metas_[i]);
  }
  out.rows_.resize(static_cast<Eigen::Index>(keep.size()), dim_);
  for (std::size_t i = 0; i < keep.size(); ++i) out.rows_.row(static_cast<Eigen::Index>(i)) = rows_.row(keep[i]);
  return out;
}

RowVec TextBank::embedding(std::size_t i) const {
  if (i >= captions_.size()) throw ModelError(ErrorKind::kInvalidArgument, "text bank: index out of range");
  return rows_.row(static_cast<Eigen::Index>(i));
}

std::vector<TextBank::Hit> TextBank::top_k(const RowVec& query, int k) const {
  if (captions_.empty() || k <= 0) return {};
  if (query.size() != dim_) throw ModelError(ErrorKind::kInvalidArgument, "text bank: query width mismatch");
  const RowVec q = normalised(query);
  const Eigen::VectorXf s = rows_ * q.transpose();
  std::vector<int> idx(captions_.size());
  for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = static_cast<int>(i);
  const std::size_t n = std::min<std::size_t>(static_cast<std::size_t>(k), idx.size());
  std::partial_sort(idx.begin(), idx.begin() + static_cast<std::ptrdiff_t>(n), idx.end(),
                    [&](int a, int b) { return s(a) > s(b) || (s(a) == s(b) && a < b); });
  std::vector<Hit> hits;
  for (std::size_t i = 0; i < n; ++i) hits.push_back({idx[i], s(idx[i])});
  return hits;
}

}  // namespace olivia::model
