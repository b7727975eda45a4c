// Tests for the byte-level BPE trainer (model/src/bpe_trainer.cpp).
#include "olivia/model/bpe_trainer.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <set>

#include "bpe_test_corpus.hpp"
#include "olivia/model/error.hpp"
#include "olivia/model/tokenizer.hpp"
#include "test_support.hpp"

namespace olivia::model {
namespace {

using olivia::test::make_captions;

TEST(BpeTrainer, LearnsMostFrequentPairsFirst) {
  // "low" x5, "lower" x2, "newest" x6, "widest" x3 (Sennrich et al.'s example).
  std::vector<std::string> corpus;
  for (int k = 0; k < 5; ++k) corpus.push_back("low");
  for (int k = 0; k < 2; ++k) corpus.push_back("lower");
  for (int k = 0; k < 6; ++k) corpus.push_back("newest");
  for (int k = 0; k < 3; ++k) corpus.push_back("widest");
  const auto merges = train_bpe(corpus, {.num_merges = 10, .min_frequency = 2});
  ASSERT_GE(merges.size(), 4u);
  // es (9: newest 6 + widest 3) ties with s t</w>; "e s" has lower symbol ids and wins.
  EXPECT_EQ(merges[0], (BpeMerge{"e", "s"}));
  EXPECT_EQ(merges[1], (BpeMerge{"es", "t</w>"}));
  EXPECT_EQ(merges[2], (BpeMerge{"l", "o"}));
  // Every merge joins symbols that exist by then.
  std::set<std::string> symbols;
  for (int b = 0; b < 256; ++b) {
    const std::string c = clip_byte_encode(std::string(1, static_cast<char>(b)));
    symbols.insert(c);
    symbols.insert(c + "</w>");
  }
  for (const auto& [l, r] : merges) {
    EXPECT_TRUE(symbols.count(l)) << l;
    EXPECT_TRUE(symbols.count(r)) << r;
    symbols.insert(l + r);
  }
}

TEST(BpeTrainer, StopsAtMinFrequencyAndCount) {
  const std::vector<std::string> corpus = {"abc abd", "xyz"};
  const auto merges = train_bpe(corpus, {.num_merges = 100, .min_frequency = 2});
  ASSERT_EQ(merges.size(), 1u);  // only "a b" occurs twice
  EXPECT_EQ(merges[0], (BpeMerge{"a", "b"}));
  EXPECT_EQ(train_bpe(corpus, {.num_merges = 100, .min_frequency = 1}).size(), 5u);
  const auto captions = make_captions(500);
  EXPECT_EQ(train_bpe(captions, {.num_merges = 50, .min_frequency = 2}).size(), 50u);
  EXPECT_THROW((void)train_bpe(captions, {.num_merges = 0}), ModelError);
}

TEST(BpeTrainer, DeterministicAndOrderIndependent) {
  auto captions = make_captions(2000, 5);
  const auto a = train_bpe(captions, {.num_merges = 800});
  std::reverse(captions.begin(), captions.end());
  const auto b = train_bpe(captions, {.num_merges = 800});
  EXPECT_EQ(a, b);
  EXPECT_EQ(format_merges(a), format_merges(train_bpe(captions, {.num_merges = 800})));
}

TEST(BpeTrainer, SkipsSpecialTokensAndUsesCleanup) {
  BpeTrainer trainer;
  trainer.add_text("<|endoftext|> HELLO hello &amp;");
  EXPECT_EQ(trainer.distinct_words(), 2u);  // "hello", "&"
}

TEST(BpeTrainer, WrittenFileLoadsAndReproducesTrainingSegmentation) {
  olivia::test::TempDir dir;
  const auto captions = make_captions(3000, 2);
  const auto merges = train_bpe(captions, {.num_merges = 2000});
  write_merges_file(dir / "merges.txt", merges);
  const std::string text = olivia::test::read_file(dir / "merges.txt");
  EXPECT_EQ(text.rfind("#version: 0.2\n", 0), 0u);
  const Tokenizer t = Tokenizer::from_file(dir / "merges.txt");
  EXPECT_EQ(t.merge_count(), merges.size());
  // Template words are frequent: each becomes one token.
  for (const char* w : {"hallway", "robot", "walking", "right"}) {
    const auto ids = t.encode(w);
    ASSERT_EQ(ids.size(), 1u) << w;
    EXPECT_EQ(t.token(ids[0]), std::string(w) + "</w>");
  }
  EXPECT_EQ(t.decode(t.encode(captions[0])).size() > 0, true);
  EXPECT_LT(t.encode(captions[0]).size(), 40u);
}

TEST(BpeTrainer, FiftyThousandCaptionsInSeconds) {
  const auto captions = olivia::test::make_varied_captions(50000, 9);
  const auto start = std::chrono::steady_clock::now();
  const auto merges = train_bpe(captions, {.num_merges = 4000, .min_frequency = 2});
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(merges.size(), 4000u);
  RecordProperty("seconds", std::to_string(s));
  std::printf("trained %zu merges on 50k captions in %.2f s\n", merges.size(), s);
  EXPECT_LT(s, 30.0);  // generous: shared CI machines; typically well under 5 s
}

TEST(BpeTrainer, WriteFailsCleanly) {
  olivia::test::TempDir dir;
  try {
    write_merges_file(dir / "no-such-dir" / "merges.txt", {{"a", "b"}});
    FAIL() << "expected an IoError";
  } catch (const olivia::IoError& e) {  // the base library's atomic write
    EXPECT_EQ(e.kind(), ErrorKind::kIo);
  }
}

}  // namespace
}  // namespace olivia::model
