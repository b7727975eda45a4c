// Real pedestrians replayed in the synthetic world: the `replay` and `replay_train`
// scenario families (scenarios.hpp).
//
// The recordings are UCY scenes in the metric world-frame form of the prediction
// literature (sim/data/real-walkers/README.md): tab-separated `frame person x y`,
// one row per person every 10 frame numbers (0.4 s), metres. A family episode picks
// one walker of the recordings' part (seed mod the number of eligible walkers), puts
// the robot where that walker starts, with its heading and speed (capped at the
// robot's v_max), gives it the walker's last position as its goal, and replays every
// other person of the same recording around it, time-shifted so that t = 0 is the
// walker's first sample. Replayed people do not react (world.hpp, PersonIntent::
// script); the walker's own path is the reference for ADE/FDE (harness.hpp).
//
// Parts: each recording's time span [first, last sample] is cut at 60 %: [first, cut)
// is the training part (`replay_train`), [cut, last] the test part (`replay`). A part's
// walkers have their whole track inside it, and the people around them are clipped
// to it, so an episode of one part shows nothing of the other's time.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "olivia/sim/world.hpp"

namespace olivia::sim {

inline constexpr double kRecordingFrameSeconds = 0.04;  // 10 frame numbers = one 0.4 s sample
inline constexpr double kReplayTrainFraction = 0.6;     // the first 60 % of a span trains

// One person's track in a recording: times (s, frame * 0.04) and positions in the
// recording's own frame (m).
struct RecordedTrack {
  int person = 0;
  TimedPath path;
  double duration() const { return path.empty() ? 0.0 : path.time.back() - path.time.front(); }
};

struct Recording {
  std::string name;                   // the file name, e.g. "crowds_zara03.txt"
  std::vector<RecordedTrack> tracks;  // by person id, ascending
  double t_first = 0, t_last = 0;     // s, the recording's first and last sample
};

// Reads one recording. Throws SimError naming the file (and the line for content
// problems): kNotFound when it cannot be opened, kCorrupt for an empty file, a row
// with other than 4 columns, a value that is not a (finite) number, a person id or
// frame that is not a whole number, or a person whose frames do not increase.
Recording load_recording(const std::string& path);

// The directory holding the recordings: $OLIVIA_REAL_WALKERS when set and not empty,
// else sim/data/real-walkers of the source tree this library was built from.
std::string real_walkers_dir();
// The recordings the families use, in their fixed order.
const std::vector<std::string>& replay_recording_files();

enum class ReplayPart {
  kTrain,  // the first 60 % of each recording's time span: family `replay_train`
  kTest,   // the last 40 %: family `replay`
};
// The family of a part, and the part of a family (throws SimError for another name).
std::string replay_family(ReplayPart part);
ReplayPart replay_part(const std::string& family);

// The bounds (s) of a recording's part: [t0, t1) for training, [t0, t1] for the test.
struct TimeSpan {
  double t0 = 0, t1 = 0;
};
TimeSpan part_span(const Recording& recording, ReplayPart part);

// Who may be replaced by the robot, per part.
struct ReplayCriteria {
  double min_duration = 6.0;      // s, first to last sample
  double min_displacement = 4.0;  // m, start to end
  // The real path must itself be a collision-free answer: while both are present,
  // everyone keeps at least this centre distance from the walker (robot radius 0.3
  // + replayed body 0.2), so a robot driven exactly along it touches nobody.
  double min_clearance = 0.5;  // m
};

struct ReplayWalker {
  std::size_t recording = 0;  // index into the recordings given
  std::size_t track = 0;      // index into that recording's tracks
  int person = 0;
};
// Eligible walkers of a part: the whole track inside the part's span and the criteria
// met. In a fixed order: round robin over the recordings (the first eligible walker
// of each recording, then the second of each, ...; by person id within a recording),
// so that seeds 0, 1, 2, ... alternate between the scenes.
std::vector<ReplayWalker> eligible_walkers(const std::vector<Recording>& recordings,
                                           ReplayPart part, const ReplayCriteria& criteria = {});

// The families' recordings from `dir` (real_walkers_dir() when empty).
std::vector<Recording> load_replay_recordings(const std::string& dir = {});

// Builds a replay episode: the walker eligible_walkers(...)[seed mod count] of `part`.
// Throws SimError(kInvalidArgument) when the part has no eligible walker.
World make_replay_world(const std::vector<Recording>& recordings, ReplayPart part,
                        std::uint64_t seed);

}  // namespace olivia::sim
