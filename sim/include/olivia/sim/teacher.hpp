// The teacher: for every frame a long caption T_l and a short caption T_s in the
// style of the paper's Fig. 2 (the social scenario; the people and objects in
// view with colours, positions and motion relative to the robot; mobility aids,
// children, the way people face, signs and markings, door states; and the
// high-level navigation action), written from the Scene's ground truth and the
// expert's Action. It stands in for the large VLM (GPT-4o) of paper section IV-A.
//
// Phrasing varies per frame (a seeded choice of sentence order, templates,
// synonyms and colour names) so that a text encoder has to learn meaning, not a
// template. The action is always stated with a phrase from a fixed lexicon that
// the descriptions never use, so action_from_caption() recovers it from any of
// the teacher's phrasings (and, best effort, from a VLM's or an operator's).
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "olivia/sim/camera.hpp"
#include "olivia/sim/scene.hpp"

namespace olivia::sim {

struct TeacherConfig {
  CameraConfig camera;              // what counts as "in view"
  double describe_range = 12.0;     // m: people and things further away are not described
  int max_people = 4;               // people or groups described in the long caption
  int max_things = 3;               // objects, doors and signs described in the long caption
  std::size_t max_long_tokens = 200;  // estimate_clip_tokens bound (Long-CLIP allows 248)
  std::size_t max_short_tokens = 60;  // estimate_clip_tokens bound (CLIP allows 77)
  std::size_t max_long_words = 110;
  std::size_t max_short_words = 25;
};

struct Captions {
  std::string long_text;   // T_l
  std::string short_text;  // T_s
};

// Both captions for one frame. `seed` picks the phrasing (use a per-frame seed).
Captions make_captions(const Scene& scene, Action action, std::uint64_t seed,
                       const TeacherConfig& config = {});

// The navigation action a caption states, or nothing when no action phrase is
// found. Matches whole words against the action lexicon, skips negated phrases
// ("do not turn left"), and prefers the sentence that gives a directive.
std::optional<Action> action_from_caption(std::string_view text);

// A conservative upper bound on the number of CLIP BPE tokens of a text,
// including the start and end tokens: every word counts ceil(letters / 4),
// every digit and punctuation mark one.
std::size_t estimate_clip_tokens(std::string_view text);

// The colour words the teacher uses (for tests and for masking content words).
const std::vector<std::string>& teacher_colour_words();

}  // namespace olivia::sim
