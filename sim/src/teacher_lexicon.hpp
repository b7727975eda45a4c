// Private to olivia_sim: the teacher's vocabulary shared by the caption writer
// (teacher.cpp) and the caption reader (teacher_lexicon.cpp).
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "olivia/sim/rng.hpp"
#include "olivia/sim/scene.hpp"

namespace olivia::sim::detail {

// Phrases (lower case, whole words) that state each action. The writer picks
// from the first `writer_count` of them; the reader knows them all. No other
// sentence the teacher writes contains any of these word sequences.
struct ActionLexicon {
  std::vector<std::string> phrases;
  std::size_t writer_count;
};
const ActionLexicon& action_lexicon(Action action);

// A colour's name, one of a few synonyms picked by rng (nearest named colour).
std::string colour_name(const Color& c, Rng& rng);
// The canonical name (first synonym) of the nearest named colour.
std::string colour_base_name(const Color& c);

template <typename T>
const T& pick(Rng& rng, const std::vector<T>& options) {
  return options[static_cast<std::size_t>(rng.uniform_int(0, static_cast<int>(options.size()) - 1))];
}
inline std::string pick(Rng& rng, std::initializer_list<const char*> options) {
  const int i = rng.uniform_int(0, static_cast<int>(options.size()) - 1);
  return std::string(*(options.begin() + i));
}

inline std::string pick(Rng& rng, std::initializer_list<std::string> options) {
  const int i = rng.uniform_int(0, static_cast<int>(options.size()) - 1);
  return *(options.begin() + i);
}

// Lower-case words (letters and apostrophes; digits are their own words).
std::vector<std::string> caption_words(std::string_view text);

}  // namespace olivia::sim::detail
