// TextBank (D_T): exact cosine top-k.
#include <gtest/gtest.h>

#include "olivia/model/error.hpp"
#include "olivia/model/text_bank.hpp"

namespace om = olivia::model;

TEST(TextBank, TopKByCosine) {
  om::TextBank b;
  om::RowVec e(3);
  e << 1, 0, 0;
  b.add("x", e * 5);
  e << 0, 1, 0;
  b.add("y", e);
  e << 1, 1, 0;
  b.add("xy", e);
  om::RowVec q(3);
  q << 2, 0.1f, 0;
  const auto hits = b.top_k(q, 2);
  ASSERT_EQ(hits.size(), 2u);
  EXPECT_EQ(b.caption(hits[0].index), "x");
  EXPECT_EQ(b.caption(hits[1].index), "xy");
  EXPECT_NEAR(hits[0].score, 2 / std::sqrt(4.01f), 1e-6);
  EXPECT_NEAR(b.embedding(0).norm(), 1.0f, 1e-6);
  EXPECT_EQ(b.top_k(q, 10).size(), 3u);
  EXPECT_TRUE(om::TextBank(3).top_k(q, 1).empty());
  om::RowVec bad(2);
  bad << 1, 0;
  EXPECT_THROW(b.add("bad", bad), om::ModelError);
  EXPECT_THROW(b.add("zero", om::RowVec::Zero(3)), om::ModelError);
}

// Row metadata travels with its row: through add, add_all and without().
TEST(TextBank, RowMetadataAndWithout) {
  om::TextBank b(2);
  om::RowVec e(2);
  e << 1, 0;
  b.add("seed", e);
  om::Mat two(2, 2);
  two << 0, 3, 1, 1;
  b.add_all({"a", "b"}, two, {{11, 101}, {12, 102}});
  ASSERT_EQ(b.size(), 3u);
  EXPECT_EQ(b.meta(0).entry_id, 0);
  EXPECT_FALSE(b.meta(0).caption_id.has_value());
  EXPECT_EQ(b.meta(2).entry_id, 12);
  EXPECT_EQ(*b.meta(2).caption_id, 102);
  EXPECT_THROW(b.add_all({"c"}, two.topRows(1), {{1, 1}, {2, 2}}), om::ModelError);
  const om::TextBank kept = b.without([](const om::BankRowMeta& m) { return m.caption_id == 101; });
  ASSERT_EQ(kept.size(), 2u);
  EXPECT_EQ(kept.caption(1), "b");
  EXPECT_EQ(kept.meta(1).entry_id, 12);
  EXPECT_EQ((kept.embeddings().row(1) - b.embeddings().row(2)).cwiseAbs().maxCoeff(), 0.0f);  // bit for bit
  EXPECT_EQ(b.size(), 3u);  // the original is unchanged
  EXPECT_EQ(b.without([](const om::BankRowMeta&) { return true; }).size(), 0u);
}
