// Test corpora for the tokenizer and BPE trainer tests: Fig. 2-style navigation captions
// made from templates, and hand-written sentences that stress the text pipeline.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace olivia::test {

// `n` captions, deterministic for a given seed (a small LCG, no <random> differences).
inline std::vector<std::string> make_captions(std::size_t n, std::uint32_t seed = 1) {
  static const char* kScenes[] = {"narrow hallway", "blind corner", "busy lobby", "doorway",
                                  "crowded corridor", "queue at the elevator", "open atrium"};
  static const char* kPeople[] = {"a man", "a woman", "two people", "a child", "a group of three",
                                  "an elderly person with a walker", "a person in a wheelchair"};
  static const char* kColours[] = {"red", "blue", "green", "yellow", "black", "white", "grey",
                                   "orange", "purple", "brown"};
  static const char* kClothes[] = {"jacket", "shirt", "coat", "hoodie", "dress", "sweater"};
  static const char* kMotion[] = {"walking towards the robot", "standing still", "walking away",
                                  "crossing from left to right", "approaching from the right",
                                  "waiting near the wall", "talking in a group"};
  static const char* kActions[] = {"keep right and pass slowly", "yield and wait",
                                   "veer right to give space", "slow down at the corner",
                                   "go around the group, not through it", "continue straight",
                                   "stop and let them pass"};
  std::uint32_t s = seed * 2654435761u + 12345u;
  auto pick = [&s](std::size_t count) {
    s = s * 1664525u + 1013904223u;
    return static_cast<std::size_t>((s >> 8) % count);
  };
  std::vector<std::string> out;
  out.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    std::string c = "In a ";
    c += kScenes[pick(7)];
    c += ", ";
    c += kPeople[pick(7)];
    c += " wearing a ";
    c += kColours[pick(10)];
    c += ' ';
    c += kClothes[pick(6)];
    c += " is ";
    c += kMotion[pick(7)];
    c += ", about " + std::to_string(1 + pick(9)) + "." + std::to_string(pick(10)) + " m ahead. ";
    c += "The robot should ";
    c += kActions[pick(7)];
    c += pick(3) == 0 ? "!" : ".";
    if (pick(4) == 0) c += " It's the person's right of way; they're close.";
    out.push_back(std::move(c));
  }
  return out;
}

// Captions with a large open vocabulary: each template caption gets a few made-up
// names (2-4 random syllables) and a number, so BPE has thousands of pairs to learn.
inline std::vector<std::string> make_varied_captions(std::size_t n, std::uint32_t seed = 1) {
  static const char* kSyllables[] = {"ka", "lo", "mi", "ren", "tu", "sha", "vor", "el", "qui",
                                     "dra", "no", "pex", "ul", "zan", "bri", "cto", "fy", "gha",
                                     "jo", "wen", "xi", "yom", "ae", "ost", "pru", "sal", "tev",
                                     "umb", "vik", "zo", "ber", "cal", "dun", "fen", "gor", "hil"};
  std::vector<std::string> out = make_captions(n, seed);
  std::uint32_t s = seed * 747796405u + 2891336453u;
  auto next = [&s](std::size_t count) {
    s = s * 1664525u + 1013904223u;
    return static_cast<std::size_t>((s >> 8) % count);
  };
  for (std::string& c : out) {
    for (int w = 0; w < 3; ++w) {
      c += ' ';
      const std::size_t syllables = 2 + next(3);
      for (std::size_t k = 0; k < syllables; ++k) c += kSyllables[next(36)];
    }
    c += " room " + std::to_string(next(5000));
  }
  return out;
}

// Sentences covering punctuation, contractions, digits, accents (composed and
// decomposed), Greek, Cyrillic, CJK, emoji, HTML entities, quotes, controls, specials.
inline std::vector<std::string> tricky_sentences() {
  return {
      "Hello, World!",
      "  Lots   of\twhite\nspace\r\n here  ",
      "It's a robot; they're walking, we've seen it, I'm sure, you'll see, he'd go.",
      "IT'S LOUD. THEY'RE HERE. WE'LL WAIT.",
      "Numbers: 0 12 345 6789 3.14159 1,000,000 and 2nd 3rd 42nd",
      "Café, naïve, résumé, façade, jalapeño, Ærøskøbing, Straße, Œuvre",
      "Cafe\xCC\x81 and re\xCC\x81sume\xCC\x81 (decomposed accents)",
      "Vie\xCC\xA3\xCC\x82t Nam",
      "Ελληνικά: Καλημέρα κόσμε, ΟΔΥΣΣΕΥΣ",
      "Русский текст: Привет, мир! ЁЖИК в тумане.",
      "Українська: Їжак, Ґанок, Єдність",
      "中文字符和日本語のテキスト、한국어 텍스트",
      "Emoji 🤖🚶‍♀️👩‍🦽 and ❤️ hearts 👍🏽!",
      "Entities: &amp; &lt;tag&gt; &quot;quoted&quot; &#39;apos&#39; &#x263A; &#9731; &eacute;",
      "More: caf&eacute; &hellip; &mdash; &nbsp;x &copy;2024 &amp;amp; &ampfoo &notanentity;",
      "Numeric edge: &#0; &#128; &#150; &#xD800; &#1114112; &#x110000; &#65; &#x41",
      "\xE2\x80\x9C" "Curly\xE2\x80\x9D quotes and \xE2\x80\x98single\xE2\x80\x99 ones, it\xE2\x80\x99s",
      "Full-width: \xEF\xBC\xA8\xEF\xBD\x85\xEF\xBD\x8C\xEF\xBD\x8C\xEF\xBD\x8F\xEF\xBC\x81 "
      "\xEF\xBC\x91\xEF\xBC\x92\xEF\xBC\x93",
      "Ligatures: \xEF\xAC\x81nd the \xEF\xAC\x82oor, e\xEF\xAC\x83" "cient",
      "Controls:\x01\x02 bell\x07 tab\x0b vt\x1c fs \x7f del",
      "Special tokens <|startoftext|> inside <|endoftext|> text!!!<|endoftext|>",
      "\xC4\xB0stanbul and D\xC4\xB1YARBAKIR, \xC4\xB0I",
      "Long s: it'\xC5\xBF and \xE1\xBA\x9E and K (Kelvin \xE2\x84\xAA)",
      "Symbols: $5.99 @home #hashtag 50% a+b=c ~tilde~ ^caret^ |pipe| \\back\\slash",
      "Punctuation runs: ?!?! ... --- *** ((nested)) [brackets] {braces} <angles>",
      "Apostrophes: don't can't won't 'quoted' rock'n'roll o'clock '' 's 'S",
      "URL https://example.com/path?q=1&x=2 and email a.b@c.de",
      "Mixed1234letters and l33t sp34k x2 3x",
      "Superscripts ² ³ ¹ and fractions ½ ¾ and roman Ⅻ ⅻ and circled ① ⑳",
      "Arabic العربية and Hebrew עברית and Hindi हिन्दी",
      "Thai ภาษาไทย and Devanagari क़ (nukta)",
      "",
      "   ",
      "a",
      "'",
      "A very long caption that keeps going and going with many words so that the token "
      "count clearly passes the seventy-seven token context of CLIP and also exercises the "
      "truncation logic where the end-of-text token must stay last; it describes a narrow "
      "hallway, two people approaching front-on, a wet floor sign on the right, a door that "
      "is half open, a child running, and a robot that should keep right and slow down "
      "while giving the group plenty of space before continuing towards its goal.",
  };
}

}  // namespace olivia::test
