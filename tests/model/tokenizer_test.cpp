// Tests for the CLIP-compatible BPE tokenizer (model/src/tokenizer.cpp, clip_text.cpp),
// including the parity check against the independent Python reference
// tests/model/parity/clip_tokenizer_ref.py.
#include "olivia/model/tokenizer.hpp"

#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <thread>

#include "bpe_test_corpus.hpp"
#include "olivia/model/bpe_trainer.hpp"
#include "olivia/model/error.hpp"
#include "test_support.hpp"

namespace olivia::model {
namespace {

using olivia::test::make_captions;
using olivia::test::tricky_sentences;

// "Ġ" is how CLIP's alphabet writes a space byte; words here have none, so merges are
// plain letters.
Tokenizer small_tokenizer() {
  return Tokenizer::from_merges_text(
      "#version: 0.2\n"
      "h e\n"
      "l l\n"
      "he ll\n"
      "o</w> x\n"  // never applies: x is not after o</w>
      "hell o</w>\n"
      "w o\n"
      "r l\n"
      "rl d</w>\n"
      "wo rld</w>\n");
}

ErrorKind kind_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const ModelError& e) {
    return e.kind();
  }
  ADD_FAILURE() << "expected a ModelError";
  return ErrorKind::kInternal;
}

TEST(ByteAlphabet, MatchesClipMapping) {
  EXPECT_EQ(clip_byte_to_unicode('!'), U'!');
  EXPECT_EQ(clip_byte_to_unicode('~'), U'~');
  EXPECT_EQ(clip_byte_to_unicode(0xA1), U'\u00A1');
  EXPECT_EQ(clip_byte_to_unicode(0x00), U'\u0100');
  EXPECT_EQ(clip_byte_to_unicode(' '), U'\u0120');  // Ġ
  EXPECT_EQ(clip_byte_to_unicode(0xAD), U'\u0143');  // the last non-printable byte
  EXPECT_EQ(clip_byte_encode("a b"), "a\xC4\xA0" "b");
}

TEST(Vocab, LayoutIsClips) {
  const Tokenizer t = small_tokenizer();
  EXPECT_EQ(t.merge_count(), 9u);
  EXPECT_EQ(t.vocab_size(), 512u + 9u + 2u);
  EXPECT_EQ(t.token(0), "!");
  EXPECT_EQ(t.token(256), "!</w>");
  EXPECT_EQ(t.token(512), "he");
  EXPECT_EQ(t.token(520), "world</w>");
  EXPECT_EQ(t.sot_id(), 521);
  EXPECT_EQ(t.eot_id(), 522);
  EXPECT_EQ(t.token_id("hello</w>"), std::optional<std::int32_t>(516));
  EXPECT_FALSE(t.token_id("nope").has_value());
  EXPECT_EQ(kind_of([&] { (void)t.token(523); }), ErrorKind::kInvalidArgument);
  EXPECT_EQ(kind_of([&] { (void)t.token(-1); }), ErrorKind::kInvalidArgument);
}

TEST(Encode, AppliesMergesByRank) {
  const Tokenizer t = small_tokenizer();
  EXPECT_EQ(t.encode("Hello WORLD"), (std::vector<std::int32_t>{516, 520}));
  // "hel" has no full-word merge: he + l</w>.
  const std::int32_t l_eow = *t.token_id("l</w>");
  EXPECT_EQ(t.encode("hel"), (std::vector<std::int32_t>{512, l_eow}));
  EXPECT_TRUE(t.encode("").empty());
  EXPECT_TRUE(t.encode(" \t\n ").empty());
  EXPECT_EQ(t.encode("<|startoftext|> hello <|endoftext|>"),
            (std::vector<std::int32_t>{t.sot_id(), 516, t.eot_id()}));
}

TEST(Decode, RestoresTextWithWordSpaces) {
  const Tokenizer t = small_tokenizer();
  EXPECT_EQ(t.decode(t.encode("Hello, World!")), "hello , world ! ");
  EXPECT_EQ(t.decode(t.encode("Привет ☺")), "привет ☺ ");
  const std::vector<std::int32_t> bad = {5, 9999};
  EXPECT_EQ(kind_of([&] { (void)t.decode(bad); }), ErrorKind::kInvalidArgument);
  // Half of a two-byte character decodes to U+FFFD, as errors="replace".
  const std::vector<std::int32_t> half = {*t.token_id("\xC3\x90")};  // byte 0xD0 of "П"
  EXPECT_EQ(t.decode(half), "\xEF\xBF\xBD");
}

TEST(Clean, FollowsClipSteps) {
  EXPECT_EQ(clip_clean_text("  Hello\t\n  WORLD  "), "hello world");
  EXPECT_EQ(clip_clean_text("&amp;amp; &lt;b&gt; &quot;x&quot; &#39;y&#39; &#x263A;"),
            "& <b> \"x\" 'y' \xE2\x98\xBA");
  EXPECT_EQ(clip_clean_text("&ampfoo &zzunknown; &#150;"), "&foo &zzunknown; \xE2\x80\x93");
  EXPECT_EQ(clip_clean_text("&notit;"), "\xC2\xACit;");  // longest legacy prefix ("not")
  EXPECT_EQ(clip_clean_text("a&nbsp;b"), "a b");  // U+00A0 is whitespace
  EXPECT_EQ(clip_clean_text("\xE2\x80\x9CHi\xE2\x80\x9D it\xE2\x80\x99s"), "\"hi\" it's");
  EXPECT_EQ(clip_clean_text("Cafe\xCC\x81"), "caf\xC3\xA9");            // light NFC
  EXPECT_EQ(clip_clean_text("\xEF\xAC\x81ne \xEF\xBC\xA1"), "fine a");  // ligature, width
  EXPECT_EQ(clip_clean_text("\xC4\xB0"), "i\xCC\x87");                  // İ -> i + U+0307
  EXPECT_EQ(clip_clean_text("ÀÉÎÕÜ ΑΒΓ ДЖЯ"), "àéîõü αβγ джя");
  EXPECT_EQ(clip_clean_text("a\x01" "b\x7f"), "ab");
}

TEST(Pretokenize, UsesClipPattern) {
  using V = std::vector<std::string>;
  EXPECT_EQ(clip_pretokenize("it's 2024!!! hello-world"),
            (V{"it", "'s", "2", "0", "2", "4", "!!!", "hello", "-", "world"}));
  EXPECT_EQ(clip_pretokenize("we'll they're i'm 'x"), (V{"we", "'ll", "they", "'re", "i", "'m",
                                                          "'", "x"}));
  EXPECT_EQ(clip_pretokenize("naïve привет ελλάδα"), (V{"naïve", "привет", "ελλάδα"}));
  EXPECT_EQ(clip_pretokenize("x<|endoftext|>y !!<|endoftext|>"),
            (V{"x", "<|endoftext|>", "y", "!!<|", "endoftext", "|>"}));
  EXPECT_EQ(clip_pretokenize("a\xCD\x85" "b"), (V{"a", "b"}));  // U+0345 matches nothing
  EXPECT_EQ(clip_pretokenize("²½①"), (V{"²", "½", "①"}));        // \p{N}, one at a time
}

TEST(Tokenize, PadsAndTruncatesLikeClip) {
  const Tokenizer t = small_tokenizer();
  for (std::size_t ctx : {77u, 248u}) {
    const auto row = t.tokenize("hello world", ctx);
    ASSERT_EQ(row.size(), ctx);
    EXPECT_EQ(row[0], t.sot_id());
    EXPECT_EQ(row[1], 516);
    EXPECT_EQ(row[2], 520);
    EXPECT_EQ(row[3], t.eot_id());
    for (std::size_t k = 4; k < ctx; ++k) ASSERT_EQ(row[k], 0);
  }
  std::string long_text;
  for (int k = 0; k < 300; ++k) long_text += "hello ";
  for (std::size_t ctx : {77u, 248u}) {
    const auto row = t.tokenize(long_text, ctx);
    ASSERT_EQ(row.size(), ctx);
    EXPECT_EQ(row.front(), t.sot_id());
    EXPECT_EQ(row.back(), t.eot_id());
    for (std::size_t k = 1; k + 1 < ctx; ++k) ASSERT_EQ(row[k], 516);
  }
  // Exactly full: [sot, 75 x hello, eot].
  std::string full;
  for (int k = 0; k < 75; ++k) full += "hello ";
  const auto row = t.tokenize(full, 77);
  EXPECT_EQ(row[75], 516);
  EXPECT_EQ(row[76], t.eot_id());
  EXPECT_EQ(t.tokenize("", 2), (std::vector<std::int32_t>{t.sot_id(), t.eot_id()}));
  EXPECT_EQ(kind_of([&] { (void)t.tokenize("x", 1); }), ErrorKind::kInvalidArgument);
  const std::vector<std::string> batch = {"hello", "world"};
  const auto flat = t.tokenize_batch(batch, 77);
  ASSERT_EQ(flat.size(), 154u);
  EXPECT_EQ(flat[77 + 1], 520);
}

// token_row: the padded row without its padding, for any length around the context.
TEST(Tokenize, TokenRowIsThePaddedRowWithoutPadding) {
  const Tokenizer t = small_tokenizer();
  EXPECT_EQ(t.token_row("hello world", 77), (std::vector<std::int32_t>{t.sot_id(), 516, 520, t.eot_id()}));
  for (int words : {0, 1, 9, 10, 11, 40}) {
    std::string text;
    for (int k = 0; k < words; ++k) text += "hello ";
    for (std::size_t ctx : {2u, 3u, 12u}) {
      const auto row = t.token_row(text, ctx);
      const auto padded = t.tokenize(text, ctx);
      ASSERT_LE(row.size(), ctx);
      EXPECT_EQ(row.back(), t.eot_id());
      EXPECT_EQ(std::vector<std::int32_t>(padded.begin(), padded.begin() + static_cast<std::ptrdiff_t>(row.size())), row);
      for (std::size_t k = row.size(); k < ctx; ++k) EXPECT_EQ(padded[k], 0);
      EXPECT_EQ(row.size(), std::min<std::size_t>(static_cast<std::size_t>(words), ctx - 2) + 2);
    }
  }
  EXPECT_EQ(kind_of([&] { (void)t.token_row("x", 1); }), ErrorKind::kInvalidArgument);
}

TEST(Load, RejectsBadMergesFiles) {
  olivia::test::TempDir dir;
  EXPECT_EQ(kind_of([&] { (void)Tokenizer::from_file(dir / "missing.txt"); }),
            ErrorKind::kNotFound);
  EXPECT_EQ(kind_of([] { (void)Tokenizer::from_merges_text(""); }), ErrorKind::kCorrupt);
  EXPECT_EQ(kind_of([] { (void)Tokenizer::from_merges_text("#v\na b c\n"); }),
            ErrorKind::kCorrupt);
  EXPECT_EQ(kind_of([] { (void)Tokenizer::from_merges_text("#v\nab\n"); }), ErrorKind::kCorrupt);
  EXPECT_EQ(kind_of([] { (void)Tokenizer::from_merges_text("#v\nzz q\n"); }),
            ErrorKind::kCorrupt);  // "zz" is not a symbol yet
  EXPECT_EQ(kind_of([] { (void)Tokenizer::from_merges_text("\x1f\x8b\x08"); }),
            ErrorKind::kUnsupported);
  // Header only is a valid (byte-level) tokenizer; CRLF and a blank tail are fine.
  EXPECT_EQ(Tokenizer::from_merges_text("#version: 0.2\n").vocab_size(), 514u);
  EXPECT_EQ(Tokenizer::from_merges_text("#version: 0.2\r\nh e\r\n\r\n").merge_count(), 1u);
  TokenizerOptions capped;
  capped.max_merges = 2;
  const Tokenizer t = Tokenizer::from_merges_text("#v\nh e\nl l\nhe ll\n", capped);
  EXPECT_EQ(t.merge_count(), 2u);
  olivia::test::write_file(dir / "m.txt", "#v\nh e\n");
  EXPECT_EQ(Tokenizer::from_file(dir / "m.txt").merge_count(), 1u);
}

TEST(Robustness, ArbitraryBytesNeverThrow) {
  const Tokenizer t = small_tokenizer();
  std::mt19937 rng(7);
  for (int iter = 0; iter < 3000; ++iter) {
    std::string s(rng() % 64, '\0');
    for (char& c : s) c = static_cast<char>(rng() & 0xFF);
    if (iter % 3 == 0) s = "&#" + s + "&amp" + s;  // entity parser on garbage
    const auto ids = t.encode(s);
    for (std::int32_t id : ids) ASSERT_LT(static_cast<std::size_t>(id), t.vocab_size());
    (void)t.decode(ids);
    (void)t.tokenize(s, 77);
  }
  // Truncated and overlong sequences, lone surrogates, values past U+10FFFF.
  for (const char* s : {"\xC3", "\xE2\x82", "\xF0\x9F\x98", "\xC0\xAF", "\xED\xA0\x80",
                        "\xF4\x90\x80\x80", "\xFF\xFE", "a\x80" "b"}) {
    EXPECT_NO_THROW((void)t.encode(s));
  }
  EXPECT_EQ(clip_clean_text("a\xC3"), "a\xEF\xBF\xBD");
}

TEST(Concurrency, ManyThreadsAgreeWithOneThread) {
  const std::vector<std::string> corpus = make_captions(400, 3);
  TokenizerOptions opts;
  opts.cache_capacity = 64;  // small: forces evictions while threads race
  const Tokenizer t(train_bpe(corpus, {.num_merges = 300, .min_frequency = 2}), opts);
  std::vector<std::vector<std::int32_t>> expected;
  for (const auto& s : corpus) expected.push_back(t.tokenize(s, 77));
  std::vector<std::thread> threads;
  std::vector<int> mismatches(8, 0);
  for (int k = 0; k < 8; ++k) {
    threads.emplace_back([&, k] {
      const Tokenizer copy = t;  // copies share the cache
      for (int rep = 0; rep < 3; ++rep)
        for (std::size_t i = 0; i < corpus.size(); ++i) {
          const std::size_t j = (i * 7 + static_cast<std::size_t>(k) * 13) % corpus.size();
          if (copy.tokenize(corpus[j], 77) != expected[j]) ++mismatches[k];
        }
    });
  }
  for (auto& th : threads) th.join();
  for (int m : mismatches) EXPECT_EQ(m, 0);
}

// --- parity with the Python reference ------------------------------------------------

bool python_reference_available() {
  return std::system("/usr/bin/python3 -c 'import regex' >/dev/null 2>&1") == 0;
}

// With OLIVIA_REQUIRE_PYTHON_PARITY set (the ctest entry model.tokenizer.python_parity in
// tests/model/tokenizer.cmake) a missing reference fails and the code point sweep runs
// (~30 s); otherwise a missing reference skips and only the sentence corpus is compared.
TEST(PythonParity, IdsEqualIndependentReference) {
  const bool required = std::getenv("OLIVIA_REQUIRE_PYTHON_PARITY") != nullptr;
  if (!python_reference_available()) {
    if (required) FAIL() << "/usr/bin/python3 with python3-regex is required (scripts/bootstrap)";
    GTEST_SKIP() << "/usr/bin/python3 with python3-regex not installed";
  }
  olivia::test::TempDir dir("olivia-tok-parity");
  std::vector<std::string> train = make_captions(3000, 11);
  const std::vector<std::string> tricky = tricky_sentences();
  for (int rep = 0; rep < 5; ++rep) train.insert(train.end(), tricky.begin(), tricky.end());
  const auto merges = train_bpe(train, {.num_merges = 2000, .min_frequency = 2});
  ASSERT_GT(merges.size(), 500u);
  write_merges_file(dir / "merges.txt", merges);
  {
    std::ofstream corpus(dir / "corpus.jsonl", std::ios::binary);
    std::vector<std::string> texts = tricky;
    const auto extra = make_captions(200, 99);
    texts.insert(texts.end(), extra.begin(), extra.end());
    for (const auto& s : texts) {
      // JSON needs valid UTF-8; the corpus is valid (its controls are escaped by dump).
      corpus << nlohmann::json{{"text", s}}.dump() << "\n";
    }
  }
  const std::string script =
      (olivia::test::source_dir() / "tests/model/parity/clip_tokenizer_ref.py").string();
  const std::string cmd = "/usr/bin/python3 '" + script + "' --merges '" +
                          (dir / "merges.txt").string() + "' --corpus '" +
                          (dir / "corpus.jsonl").string() + "' --out '" +
                          (dir / "expected.jsonl").string() + "' --context 77" +
                          (required ? " --sweep" : "");
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;

  const Tokenizer t = Tokenizer::from_file(dir / "merges.txt");
  std::ifstream in(dir / "expected.jsonl");
  std::string line;
  std::size_t rows = 0, bad = 0;
  while (std::getline(in, line)) {
    const auto row = nlohmann::json::parse(line);
    const std::string text = row.at("text").get<std::string>();
    const auto ids = row.at("ids").get<std::vector<std::int32_t>>();
    const auto tokens = row.at("tokens").get<std::vector<std::int32_t>>();
    ++rows;
    const auto got = t.encode(text);
    if (got != ids || t.tokenize(text, 77) != tokens ||
        t.decode(got) != row.at("decoded").get<std::string>()) {
      if (++bad <= 5) {
        ADD_FAILURE() << "mismatch for " << nlohmann::json(text).dump() << "\n python: "
                      << nlohmann::json(ids).dump() << "\n c++:    " << nlohmann::json(got).dump();
      }
    }
  }
  EXPECT_GT(rows, required ? 5000u : 200u);  // the sweep adds thousands of groups
  EXPECT_EQ(bad, 0u) << "of " << rows << " texts";
}

}  // namespace
}  // namespace olivia::model
