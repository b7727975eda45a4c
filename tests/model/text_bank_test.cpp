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
