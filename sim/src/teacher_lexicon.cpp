// The teacher's vocabulary and the caption reader (teacher.hpp, teacher_lexicon.hpp).
#include "teacher_lexicon.hpp"

#include <algorithm>
#include <cctype>
#include <limits>

#include "olivia/sim/teacher.hpp"

namespace olivia::sim {
namespace detail {
namespace {

struct NamedColour {
  Color rgb;
  std::vector<std::string> names;  // first: the canonical name
};

const std::vector<NamedColour>& palette() {
  static const std::vector<NamedColour> p = {
      {{200, 30, 30}, {"red", "bright red", "scarlet", "crimson"}},
      {{100, 30, 30}, {"maroon", "dark red", "burgundy"}},
      {{30, 60, 170}, {"blue", "royal blue", "cobalt blue"}},
      {{40, 60, 110}, {"navy", "navy blue", "dark blue"}},
      {{90, 170, 210}, {"light blue", "sky blue", "pale blue"}},
      {{30, 140, 60}, {"green", "emerald", "bright green"}},
      {{40, 90, 50}, {"dark green", "forest green", "olive green"}},
      {{230, 200, 40}, {"yellow", "mustard", "golden yellow"}},
      {{240, 240, 240}, {"white", "off-white", "cream"}},
      {{25, 25, 30}, {"black", "jet black", "dark"}},
      {{60, 60, 60}, {"dark grey", "charcoal", "dark gray"}},
      {{115, 115, 115}, {"grey", "gray", "mid grey"}},
      {{185, 185, 190}, {"light grey", "silver", "pale grey"}},
      {{130, 40, 150}, {"purple", "violet", "plum"}},
      {{240, 130, 30}, {"orange", "bright orange", "tangerine"}},
      {{150, 90, 50}, {"brown", "chestnut", "rust brown"}},
      {{95, 75, 55}, {"dark brown", "chocolate brown", "coffee brown"}},
      {{150, 130, 100}, {"beige", "khaki", "tan"}},
      {{220, 120, 160}, {"pink", "rose", "salmon pink"}},
  };
  return p;
}

const NamedColour& nearest(const Color& c) {
  const NamedColour* best = &palette().front();
  long best_d = std::numeric_limits<long>::max();
  for (const auto& n : palette()) {
    // Weighted RGB distance (green matters most to the eye).
    const long dr = long(c.r) - n.rgb.r, dg = long(c.g) - n.rgb.g, db = long(c.b) - n.rgb.b;
    const long d = 3 * dr * dr + 4 * dg * dg + 2 * db * db;
    if (d < best_d) {
      best_d = d;
      best = &n;
    }
  }
  return *best;
}

bool is_word_char(char c) { return std::isalpha(static_cast<unsigned char>(c)) || c == '\''; }

}  // namespace

std::string colour_name(const Color& c, Rng& rng) { return pick(rng, nearest(c).names); }
std::string colour_base_name(const Color& c) { return nearest(c).names.front(); }

const ActionLexicon& action_lexicon(Action action) {
  // Writer phrases first (read well after "should" and "to"), then reader-only ones.
  static const ActionLexicon lex[8] = {
      {{"continue straight", "keep going straight", "carry on straight ahead", "proceed straight",
        "go straight on", "hold a straight line", "stay on course", "maintain a straight path",
        "continue straight at a normal pace", "press on straight ahead", "straight", "on course",
        "carry on", "keep going", "continue ahead", "continue forward", "go ahead"},
       10},
      {{"veer left", "veer to the left", "bear left", "shift to the left", "move over to the left",
        "edge over to the left", "drift to the left", "steer a little to the left",
        "swing out to the left", "keep to the left side", "shift left", "steer left", "move left",
        "move to the left", "sidestep to the left", "bear to the left", "veer slightly left",
        "steer to the left"},
       10},
      {{"veer right", "veer to the right", "bear right", "shift to the right", "move over to the right",
        "edge over to the right", "drift to the right", "steer a little to the right",
        "swing out to the right", "keep to the right side", "shift right", "steer right", "move right",
        "move to the right", "sidestep to the right", "bear to the right", "veer slightly right",
        "steer to the right", "keep to the right"},
       10},
      {{"slow down", "reduce speed", "ease off the speed", "proceed slowly", "move more slowly",
        "decelerate", "take it slowly", "lower the speed", "go slower", "continue slowly",
        "slowly", "slower", "reduce its speed", "decrease speed", "ease off"},
       10},
      {{"stop and yield", "come to a stop", "stop and wait", "halt", "pause and give way",
        "wait in place", "hold position", "stop briefly", "yield", "give way and wait", "stop",
        "wait", "pause", "give way", "hold its position"},
       10},
      {{"turn left", "turn to the left", "make a left turn", "take the turn to the left",
        "swing round the corner to the left", "take the left turn", "left turn", "go left"},
       5},
      {{"turn right", "turn to the right", "make a right turn", "take the turn to the right",
        "swing round the corner to the right", "take the right turn", "right turn", "go right"},
       5},
      {{"follow", "fall in behind", "stay behind", "trail behind", "keep pace behind",
        "tag along behind", "walk behind", "stay in line behind"},
       6},
  };
  return lex[static_cast<int>(action)];
}

std::vector<std::string> caption_words(std::string_view text) {
  std::vector<std::string> out;
  std::string cur;
  auto flush = [&] {
    if (!cur.empty()) out.push_back(cur);
    cur.clear();
  };
  for (char c : text) {
    if (is_word_char(c)) {
      cur += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    } else {
      flush();
      if (std::isdigit(static_cast<unsigned char>(c))) out.emplace_back(1, c);
    }
  }
  flush();
  return out;
}

}  // namespace detail

const std::vector<std::string>& teacher_colour_words() {
  static const std::vector<std::string> words = [] {
    std::vector<std::string> w;
    for (const auto& n : detail::palette())
      for (const auto& name : n.names)
        for (const auto& part : detail::caption_words(name))
          if (std::find(w.begin(), w.end(), part) == w.end()) w.push_back(part);
    return w;
  }();
  return words;
}

std::size_t estimate_clip_tokens(std::string_view text) {
  std::size_t n = 2, run = 0;  // start and end tokens
  for (char c : text) {
    if (std::isalpha(static_cast<unsigned char>(c))) {
      ++run;
      continue;
    }
    n += (run + 3) / 4;
    run = 0;
    if (!std::isspace(static_cast<unsigned char>(c))) ++n;
  }
  return n + (run + 3) / 4;
}

std::optional<Action> action_from_caption(std::string_view text) {
  // Split into sentences; a sentence that gives a directive wins over one that
  // merely mentions a phrase.
  static const std::vector<std::string> cues = {"should", "must", "will", "best", "needs", "need",
                                                "recommended", "plan", "action", "ought", "wise",
                                                "better", "advisable", "sensible", "move", "safest",
                                                "navigation", "appropriate", "correct"};
  static const std::vector<std::string> negations = {"not", "don't", "never", "avoid", "no", "without",
                                                     "shouldn't", "mustn't", "cannot", "can't"};
  std::vector<std::string> sentences;
  std::string cur;
  for (char c : text) {
    cur += c;
    if (c == '.' || c == '!' || c == '?' || c == ';' || c == ':') {
      sentences.push_back(cur);
      cur.clear();
    }
  }
  if (!cur.empty()) sentences.push_back(cur);

  struct Match {
    int score;
    std::size_t sentence, pos, length;
    Action action;
  };
  std::optional<Match> best;
  for (std::size_t si = 0; si < sentences.size(); ++si) {
    const auto words = detail::caption_words(sentences[si]);
    bool directive = false;
    for (const auto& w : words) directive |= std::find(cues.begin(), cues.end(), w) != cues.end();
    for (int a = 0; a < static_cast<int>(kActionNames.size()); ++a) {
      for (const auto& phrase : detail::action_lexicon(static_cast<Action>(a)).phrases) {
        const auto pw = detail::caption_words(phrase);
        for (std::size_t i = 0; i + pw.size() <= words.size(); ++i) {
          if (!std::equal(pw.begin(), pw.end(), words.begin() + static_cast<long>(i))) continue;
          bool negated = false;
          for (std::size_t k = i >= 3 ? i - 3 : 0; k < i; ++k)
            negated |= std::find(negations.begin(), negations.end(), words[k]) != negations.end();
          if (negated) continue;
          // Directive sentences first, then longer (more specific) phrases, then earlier ones.
          const int score = (directive || i == 0 ? 1000 : 0) + 10 * static_cast<int>(pw.size());
          const Match m{score, si, i, pw.size(), static_cast<Action>(a)};
          if (!best || m.score > best->score ||
              (m.score == best->score && (m.sentence < best->sentence ||
                                          (m.sentence == best->sentence && m.pos < best->pos))))
            best = m;
        }
      }
    }
  }
  if (!best) return std::nullopt;
  return best->action;
}

}  // namespace olivia::sim
