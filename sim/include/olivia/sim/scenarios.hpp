// Scenario families. Each is parametrised (widths, counts, speeds, colours,
// placements, lighting, markings such as keep_right signs or wet_floor, door
// states) and fully determined by (family, seed): make_world("doorway", 7) is the
// same world on every run and platform (rng.hpp).
//
// The robot starts at the scene's robot pose and must reach Scene::goal, a few
// metres to ~10 m ahead. Whole scenes are placed at a seeded pose in the world
// frame, so absolute coordinates carry no information.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "olivia/sim/world.hpp"

namespace olivia::sim {

enum class FamilySplit {
  kTraining,  // used to make the training data sets
  kHeldOut,   // kept out of training: new social scenarios for the lifelong learner
  kAll,       // both of the above (every synthetic family)
};

// Every synthetic family name, in a fixed order: the paper's four first. The replay
// families are not among them (nor in any split): see replay_families().
const std::vector<std::string>& scenario_families();
// The families of real, replayed pedestrians (replay.hpp): "replay" (the recordings'
// test part) and "replay_train" (their training part). They belong to no FamilySplit,
// so data generation and the split tables never draw them; name them explicitly.
const std::vector<std::string>& replay_families();
bool is_replay(std::string_view family);
// The paper's four (narrow_hallway, blind_corner, static_groups_dynamic_people,
// dynamic_groups_dynamic_people).
const std::vector<std::string>& paper_families();
// Synthetic families in one split (queue and yield_to_vulnerable are held out).
std::vector<std::string> families_in_split(FamilySplit split);
bool is_held_out(std::string_view family);
bool is_family(std::string_view family);

// Builds the world for (family, seed). Throws SimError(kInvalidArgument) for an
// unknown family.
World make_world(std::string_view family, std::uint64_t seed);

// Expands a scenario argument: a family name (a replay family too) or a comma list of
// them, "paper4", "all" (the synthetic families), "train" or "held_out". Throws
// SimError(kInvalidArgument) otherwise.
std::vector<std::string> expand_families(std::string_view spec);

}  // namespace olivia::sim
