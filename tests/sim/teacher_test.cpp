// Tests for sim/src/teacher.cpp and teacher_lexicon.cpp: the action is
// recoverable from every caption, lengths fit CLIP and Long-CLIP, phrasing
// varies (no sentence pattern dominates), and content is true to the scene.
#include "olivia/sim/teacher.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <sstream>

#include "olivia/sim/scenarios.hpp"
#include "olivia/sim/world.hpp"

namespace olivia::sim {
namespace {

std::vector<std::string> words_of(const std::string& text) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : text) {
    if (std::isalnum(static_cast<unsigned char>(c)) || c == '\'' || c == '-') {
      cur += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    } else if (!cur.empty()) {
      out.push_back(cur);
      cur.clear();
    }
  }
  if (!cur.empty()) out.push_back(cur);
  return out;
}

// Content words (colours, numbers, nouns of people, things and places) become "_",
// so what is left is the sentence pattern.
std::string mask(const std::vector<std::string>& words) {
  static const std::set<std::string> content = [] {
    std::set<std::string> s(teacher_colour_words().begin(), teacher_colour_words().end());
    for (const char* w : {"one", "two", "three", "four", "five", "six", "seven", "eight", "person", "people",
                          "pedestrian", "pedestrians", "someone", "adult", "passer-by", "individual", "child", "kid",
                          "wheelchair", "user", "walker", "cane", "group", "cluster", "bench", "plant", "planter",
                          "bin", "trash", "can", "seat", "pillar", "column", "desk", "table", "cart", "trolley",
                          "counter", "door", "doorway", "sign", "marking", "hallway", "corridor", "passage",
                          "passageway", "lobby", "hall", "concourse", "walkway", "junction", "intersection",
                          "crossing", "queue", "line", "corner", "area", "shirt", "jacket", "top", "sweater",
                          "hoodie", "t-shirt", "coat", "trousers", "pants", "jeans", "slacks", "m", "metres",
                          "meters", "metre", "meter"})
      s.insert(w);
    return s;
  }();
  std::string out;
  for (const auto& w : words) {
    const bool number = std::all_of(w.begin(), w.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)) || c == '.'; });
    out += (content.count(w) || number) ? "_ " : w + " ";
  }
  return out;
}

std::vector<std::string> sentences_of(const std::string& text) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : text) {
    cur += c;
    if (c == '.' && !cur.empty() && !(cur.size() >= 2 && std::isdigit(static_cast<unsigned char>(cur[cur.size() - 2])))) {
      out.push_back(cur);
      cur.clear();
    }
  }
  if (!cur.empty()) out.push_back(cur);
  return out;
}

struct Frame {
  Scene scene;
  Action action;
  Captions captions;
};

// Frames from every family, a few seconds into each episode, with every action.
std::vector<Frame> make_frames(int n) {
  std::vector<Frame> frames;
  const auto& families = scenario_families();
  for (int i = 0; i < n; ++i) {
    const std::string& fam = families[static_cast<std::size_t>(i) % families.size()];
    World w = make_world(fam, static_cast<std::uint64_t>(i / families.size()));
    w.step(static_cast<int>((i * 7) % 40));
    Frame f;
    f.scene = w.scene();
    f.action = static_cast<Action>(i % 8);
    f.captions = make_captions(f.scene, f.action, static_cast<std::uint64_t>(i) * 7919u + 3u);
    frames.push_back(std::move(f));
  }
  return frames;
}

const std::vector<Frame>& frames() {
  static const std::vector<Frame> f = make_frames(3000);
  return f;
}

TEST(Teacher, ActionIsRecoverableFromEveryCaption) {
  int failures = 0;
  for (const auto& f : frames()) {
    const auto a = action_from_caption(f.captions.long_text);
    const auto b = action_from_caption(f.captions.short_text);
    if (a != f.action || b != f.action) {
      if (++failures < 6)
        ADD_FAILURE() << "action " << action_name(f.action) << "\n  long: " << f.captions.long_text
                      << "\n  short: " << f.captions.short_text;
    }
  }
  EXPECT_EQ(failures, 0);
}

TEST(Teacher, LengthsFitTheTextEncoders) {
  std::size_t max_long_words = 0, max_short_words = 0, max_long_tokens = 0, max_short_tokens = 0;
  for (const auto& f : frames()) {
    max_long_words = std::max(max_long_words, words_of(f.captions.long_text).size());
    max_short_words = std::max(max_short_words, words_of(f.captions.short_text).size());
    max_long_tokens = std::max(max_long_tokens, estimate_clip_tokens(f.captions.long_text));
    max_short_tokens = std::max(max_short_tokens, estimate_clip_tokens(f.captions.short_text));
  }
  std::printf("max words long %zu short %zu; max token estimate long %zu short %zu\n", max_long_words,
              max_short_words, max_long_tokens, max_short_tokens);
  EXPECT_LE(max_long_tokens, 248u);
  EXPECT_LE(max_short_tokens, 77u);
  EXPECT_LE(max_long_words, 120u);
  EXPECT_LE(max_short_words, 30u);
}

TEST(Teacher, NoSentencePatternDominates) {
  std::map<std::string, int> first4, whole, sentence, short_first4;
  int sentences = 0;
  for (const auto& f : frames()) {
    const auto w = words_of(f.captions.long_text);
    ++first4[mask({w.begin(), w.begin() + std::min<std::size_t>(4, w.size())})];
    ++whole[mask(w)];
    const auto sw = words_of(f.captions.short_text);
    ++short_first4[mask({sw.begin(), sw.begin() + std::min<std::size_t>(4, sw.size())})];
    for (const auto& s : sentences_of(f.captions.long_text)) {
      ++sentence[mask(words_of(s))];
      ++sentences;
    }
  }
  auto top = [](const std::map<std::string, int>& m, std::string* which) {
    int best = 0;
    for (const auto& [k, v] : m)
      if (v > best) {
        best = v;
        *which = k;
      }
    return best;
  };
  const double n = static_cast<double>(frames().size());
  std::string k1, k2, k3, k4;
  const double s_first4 = top(first4, &k1) / n, s_whole = top(whole, &k2) / n;
  const double s_sentence = top(sentence, &k3) / static_cast<double>(sentences);
  const double s_short = top(short_first4, &k4) / n;
  std::printf("over %zu long captions: %zu distinct masked openings (top share %.3f: '%s'), %zu distinct "
              "masked captions (top %.4f), %zu distinct masked sentences (top share %.3f: '%s'); short "
              "captions: top opening share %.3f ('%s')\n",
              frames().size(), first4.size(), s_first4, k1.c_str(), whole.size(), s_whole, sentence.size(),
              s_sentence, k3.c_str(), s_short, k4.c_str());
  EXPECT_LE(s_first4, 0.05);
  EXPECT_LE(s_whole, 0.01);
  EXPECT_LE(s_sentence, 0.05);
  EXPECT_LE(s_short, 0.10);
}

TEST(Teacher, Deterministic) {
  const auto& f = frames()[17];
  const auto again = make_captions(f.scene, f.action, 17u * 7919u + 3u);
  EXPECT_EQ(again.long_text, f.captions.long_text);
  EXPECT_EQ(again.short_text, f.captions.short_text);
}

Scene empty_corridor() {
  Scene s;
  s.scenario = "narrow_hallway";
  s.walls.push_back({{-2, 1.5}, {30, 1.5}, 2.5, {}});
  s.walls.push_back({{-2, -1.5}, {30, -1.5}, 2.5, {}});
  return s;
}

TEST(Teacher, ContentIsTrueToTheScene) {
  for (std::uint64_t seed = 0; seed < 200; ++seed) {
    Scene s = empty_corridor();
    Person p;
    p.pos = {3, 1.2};  // ahead on the left
    p.vel = {-1, 0};   // walking towards the robot
    p.heading = M_PI;
    p.shirt = {200, 30, 30};
    s.people.push_back(p);
    const auto c = make_captions(s, Action::kContinueStraight, seed);
    const auto w = words_of(c.long_text);
    auto has = [&](const std::string& x) { return std::find(w.begin(), w.end(), x) != w.end(); };
    EXPECT_TRUE(has("left")) << c.long_text;
    EXPECT_FALSE(has("right")) << c.long_text;
    EXPECT_TRUE(has("red") || has("scarlet") || has("crimson")) << c.long_text;
    EXPECT_FALSE(has("blue") || has("green")) << c.long_text;
  }
  for (std::uint64_t seed = 0; seed < 100; ++seed) {
    Scene s = empty_corridor();
    Person p;
    p.pos = {4, -0.8};  // on the right
    p.child = true;
    p.height = 1.2;
    s.people.push_back(p);
    Person q;
    q.id = 1;
    q.pos = {6, 0.6};
    q.aid = MobilityAid::kWheelchair;
    s.people.push_back(q);
    Door d;
    d.a = {5, 1.5};
    d.b = {6, 1.5};
    d.state = DoorState::kClosed;
    s.doors.push_back(d);
    Marking m;
    m.kind = "wet_floor";
    m.position = {3, 0.5};
    s.markings.push_back(m);
    const auto c = make_captions(s, Action::kSlowDown, seed);
    const std::string t = c.long_text;
    EXPECT_TRUE(t.find("child") != std::string::npos || t.find("kid") != std::string::npos) << t;
    EXPECT_NE(t.find("wheelchair"), std::string::npos) << t;
    EXPECT_TRUE(t.find("closed") != std::string::npos || t.find("shut") != std::string::npos) << t;
    EXPECT_NE(t.find("wet"), std::string::npos) << t;
    EXPECT_EQ(action_from_caption(t), Action::kSlowDown);
  }
  // Nobody in view is said so; people behind the robot are not described.
  Scene s = empty_corridor();
  Person behind;
  behind.pos = {-1.5, 0};
  s.people.push_back(behind);
  const auto c = make_captions(s, Action::kContinueStraight, 5);
  for (const char* noun : {"person", "pedestrian", "someone", "adult", "passer-by", "individual"})
    EXPECT_EQ(c.long_text.find(std::string(" ") + noun + " in"), std::string::npos) << c.long_text;
}

TEST(Teacher, ParsesOtherPhrasings) {
  EXPECT_EQ(action_from_caption("In the provided image, the scenario involves navigating among dynamic people in a "
                                "shopping area. To navigate safely, you should continue moving straight while "
                                "gradually turning to the right to follow the pathway."),
            Action::kContinueStraight);
  EXPECT_EQ(action_from_caption("Do not turn left here. Veer right to pass the group."), Action::kVeerRight);
  EXPECT_EQ(action_from_caption("A person is standing ahead. The robot should come to a stop."), Action::kStopAndYield);
  EXPECT_EQ(action_from_caption("Someone walks ahead; best to fall in behind them."), Action::kFollow);
  EXPECT_EQ(action_from_caption("There is a wheelchair user nearby, so reduce speed."), Action::kSlowDown);
  EXPECT_EQ(action_from_caption("Make a right turn at the end of the hallway."), Action::kTurnRight);
  EXPECT_EQ(action_from_caption("A bench and a plant."), std::nullopt);
  EXPECT_EQ(action_from_caption(""), std::nullopt);
}

TEST(Teacher, TokenEstimateIsAnUpperBoundShape) {
  EXPECT_EQ(estimate_clip_tokens(""), 2u);
  EXPECT_EQ(estimate_clip_tokens("a cat."), 2u + 1u + 1u + 1u);
  EXPECT_EQ(estimate_clip_tokens("navigating 12"), 2u + 3u + 2u);
}

}  // namespace
}  // namespace olivia::sim
