#include "olivia/sim/replay.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>

#include "olivia/sim/harness.hpp"
#include "olivia/sim/route.hpp"
#include "scenario_builder.hpp"

#ifndef OLIVIA_REAL_WALKERS_DIR
#define OLIVIA_REAL_WALKERS_DIR "sim/data/real-walkers"
#endif

namespace olivia::sim {

namespace {

constexpr double kReplayedRadius = 0.2;  // m: real pairs walk ~0.5 m apart, centre to centre
constexpr double kAbsentDistance = 1e4;  // m from the robot's start: beyond every sensor
// m: the start heading points at the first sample this far from the start.
constexpr double kHeadingBaseline = 0.2;
// s of people kept past the time limit (the expert looks 4 s ahead).
constexpr double kHorizonAfterLimit = 5.0;

[[noreturn]] void corrupt(const std::string& path, std::size_t line, const std::string& what) {
  throw SimError(ErrorKind::kCorrupt,
                 "recording " + path + " line " + std::to_string(line) + ": " + what);
}

// A whole-line number: the text must be a finite number and nothing else.
double parse_number(const std::string& path, std::size_t line, const std::string& text,
                    const char* column) {
  const char* begin = text.c_str();
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(begin, &end);
  if (end == begin || *end != '\0')
    corrupt(path, line, std::string(column) + " is not a number: '" + text + "'");
  if (!std::isfinite(v) || errno == ERANGE)
    corrupt(path, line, std::string(column) + " is not finite: '" + text + "'");
  return v;
}

long long parse_whole(const std::string& path, std::size_t line, const std::string& text,
                      const char* column) {
  const double v = parse_number(path, line, text, column);
  if (v != std::floor(v) || std::abs(v) > 1e9)
    corrupt(path, line, std::string(column) + " is not a whole number: '" + text + "'");
  return static_cast<long long>(v);
}

std::string file_name(const std::string& path) {
  const std::size_t slash = path.find_last_of('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

Vec2 rotate(const Vec2& v, double yaw) {
  const double c = std::cos(yaw), s = std::sin(yaw);
  return {c * v.x() - s * v.y(), s * v.x() + c * v.y()};
}

// The part's span is [t0, t1) for training and [t0, t1] for the test, so that a
// sample exactly at the cut belongs to the test part only.
bool in_part(const TimeSpan& span, ReplayPart part, double t) {
  return t >= span.t0 && (part == ReplayPart::kTest ? t <= span.t1 : t < span.t1);
}

// The samples of `path` in the part and within [t0, t1], times shifted by -shift.
TimedPath clip(const TimedPath& path, const TimeSpan& span, ReplayPart part, double t0, double t1,
               double shift) {
  TimedPath out;
  for (std::size_t k = 0; k < path.time.size(); ++k) {
    const double t = path.time[k];
    if (!in_part(span, part, t) || t < t0 || t > t1) continue;
    out.time.push_back(path.time[k] - shift);
    out.pos.push_back(path.pos[k]);
  }
  return out;
}

// The smallest distance between two tracks while both are present: between the
// union of their sample times both move linearly, so each interval's closest
// approach is that of a point moving linearly past the origin.
double closest_approach(const TimedPath& a, const TimedPath& b) {
  if (a.empty() || b.empty()) return std::numeric_limits<double>::infinity();
  const double t0 = std::max(a.time.front(), b.time.front());
  const double t1 = std::min(a.time.back(), b.time.back());
  if (t0 > t1) return std::numeric_limits<double>::infinity();
  std::vector<double> ts = {t0, t1};
  for (const TimedPath* p : {&a, &b})
    for (double t : p->time)
      if (t > t0 && t < t1) ts.push_back(t);
  std::sort(ts.begin(), ts.end());
  const auto rel = [&](double t) { return Vec2(path_position(a, t) - path_position(b, t)); };
  double best = rel(t0).norm();
  for (std::size_t i = 1; i < ts.size(); ++i) {
    const Vec2 d0 = rel(ts[i - 1]), d1 = rel(ts[i]);
    const Vec2 dd = d1 - d0;
    const double f =
        dd.squaredNorm() > 1e-18 ? std::clamp(-d0.dot(dd) / dd.squaredNorm(), 0.0, 1.0) : 0.0;
    best = std::min(best, (d0 + f * dd).norm());
  }
  return best;
}

}  // namespace

Recording load_recording(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw SimError(ErrorKind::kNotFound, "recording " + path + ": cannot open");
  struct Row {
    long long frame;
    Vec2 pos;
    std::size_t line;
  };
  std::map<long long, std::vector<Row>> people;
  std::string text;
  std::size_t n = 0, rows = 0;
  while (std::getline(in, text)) {
    ++n;
    if (!text.empty() && text.back() == '\r') text.pop_back();
    if (text.find_first_not_of(" \t") == std::string::npos) continue;  // blank lines
    std::istringstream fields(text);
    std::vector<std::string> col;
    for (std::string f; fields >> f;) col.push_back(f);
    if (col.size() != 4)
      corrupt(path, n,
              "expected 4 columns (frame person x y), found " + std::to_string(col.size()));
    const long long frame = parse_whole(path, n, col[0], "frame");
    const long long person = parse_whole(path, n, col[1], "person id");
    const Vec2 pos(parse_number(path, n, col[2], "x"), parse_number(path, n, col[3], "y"));
    auto& track = people[person];
    if (!track.empty() && frame <= track.back().frame) {
      corrupt(path, n,
              "person " + std::to_string(person) + "'s frame " + std::to_string(frame) +
                  " does not come after its frame " + std::to_string(track.back().frame) +
                  " (line " + std::to_string(track.back().line) + ")");
    }
    track.push_back({frame, pos, n});
    ++rows;
  }
  if (in.bad()) throw SimError(ErrorKind::kIo, "recording " + path + ": read error");
  if (rows == 0)
    throw SimError(ErrorKind::kCorrupt, "recording " + path + " line " + std::to_string(n + 1) +
                                            ": no rows (empty file)");
  Recording rec;
  rec.name = file_name(path);
  rec.t_first = std::numeric_limits<double>::infinity();
  rec.t_last = -rec.t_first;
  for (const auto& [person, samples] : people) {
    RecordedTrack t;
    t.person = static_cast<int>(person);
    for (const Row& r : samples) {
      t.path.time.push_back(static_cast<double>(r.frame) * kRecordingFrameSeconds);
      t.path.pos.push_back(r.pos);
    }
    rec.t_first = std::min(rec.t_first, t.path.time.front());
    rec.t_last = std::max(rec.t_last, t.path.time.back());
    rec.tracks.push_back(std::move(t));
  }
  return rec;
}

std::string real_walkers_dir() {
  if (const char* env = std::getenv("OLIVIA_REAL_WALKERS"); env && *env) return env;
  return OLIVIA_REAL_WALKERS_DIR;
}

const std::vector<std::string>& replay_recording_files() {
  static const std::vector<std::string> files = {"crowds_zara03.txt", "uni_examples.txt"};
  return files;
}

std::string replay_family(ReplayPart part) {
  return part == ReplayPart::kTest ? "replay" : "replay_train";
}

ReplayPart replay_part(const std::string& family) {
  if (family == "replay") return ReplayPart::kTest;
  if (family == "replay_train") return ReplayPart::kTrain;
  throw SimError(ErrorKind::kInvalidArgument, "not a replay family: '" + family + "'");
}

TimeSpan part_span(const Recording& recording, ReplayPart part) {
  const double cut =
      recording.t_first + kReplayTrainFraction * (recording.t_last - recording.t_first);
  return part == ReplayPart::kTrain ? TimeSpan{recording.t_first, cut}
                                    : TimeSpan{cut, recording.t_last};
}

std::vector<ReplayWalker> eligible_walkers(const std::vector<Recording>& recordings,
                                           ReplayPart part, const ReplayCriteria& criteria) {
  std::vector<std::vector<ReplayWalker>> per(recordings.size());
  for (std::size_t r = 0; r < recordings.size(); ++r) {
    const Recording& rec = recordings[r];
    const TimeSpan span = part_span(rec, part);
    for (std::size_t k = 0; k < rec.tracks.size(); ++k) {
      const TimedPath& p = rec.tracks[k].path;
      if (p.empty()) continue;
      const double t0 = p.time.front(), t1 = p.time.back();
      if (!in_part(span, part, t0) || !in_part(span, part, t1)) continue;
      if (t1 - t0 < criteria.min_duration - 1e-9) continue;
      if ((p.pos.back() - p.pos.front()).norm() < criteria.min_displacement) continue;
      bool clear = true;
      for (std::size_t j = 0; j < rec.tracks.size() && clear; ++j) {
        if (j != k) clear = closest_approach(p, rec.tracks[j].path) >= criteria.min_clearance;
      }
      if (clear) per[r].push_back({r, k, rec.tracks[k].person});
    }
  }
  // Round robin over the recordings, so that a few seeds already cover every scene.
  std::vector<ReplayWalker> out;
  for (std::size_t i = 0;; ++i) {
    bool any = false;
    for (const auto& list : per) {
      if (i >= list.size()) continue;
      out.push_back(list[i]);
      any = true;
    }
    if (!any) return out;
  }
}

std::vector<Recording> load_replay_recordings(const std::string& dir) {
  const std::string d = dir.empty() ? real_walkers_dir() : dir;
  std::vector<Recording> out;
  for (const auto& f : replay_recording_files()) out.push_back(load_recording(d + "/" + f));
  return out;
}

World make_replay_world(const std::vector<Recording>& recordings, ReplayPart part,
                        std::uint64_t seed) {
  const std::string family = replay_family(part);
  const auto walkers = eligible_walkers(recordings, part);
  if (walkers.empty())
    throw SimError(ErrorKind::kInvalidArgument, family + ": no eligible walker in the recordings");
  const ReplayWalker& w = walkers[static_cast<std::size_t>(seed % walkers.size())];
  const Recording& rec = recordings[w.recording];
  const TimedPath& me = rec.tracks[w.track].path;
  const TimeSpan span = part_span(rec, part);
  const double t0 = me.time.front();
  const double duration = me.time.back() - t0;
  const double time_limit = 2.0 * duration + 10.0;

  // Local frame: the walker's start at the origin, its start heading along +x (the
  // bearing of the first sample kHeadingBaseline away, i.e. the first segment's
  // velocity for anyone walking; towards the goal if it never gets that far).
  const Vec2 origin = me.pos.front();
  Vec2 ahead = me.pos.back() - origin;
  for (const Vec2& p : me.pos) {
    if ((p - origin).norm() >= kHeadingBaseline) {
      ahead = p - origin;
      break;
    }
  }
  const double yaw0 = std::atan2(ahead.y(), ahead.x());
  const auto local = [&](const Vec2& p) { return rotate(p - origin, -yaw0); };

  detail::Builder b(family, seed);
  std::vector<std::pair<int, TimedPath>> scripts;  // person index in the scene, local path
  for (std::size_t k = 0; k < rec.tracks.size(); ++k) {
    if (k == w.track) continue;
    TimedPath p =
        clip(rec.tracks[k].path, span, part, t0, t0 + time_limit + kHorizonAfterLimit, t0);
    if (p.empty()) continue;
    for (auto& q : p.pos) q = local(q);
    const Vec2 v = path_velocity(p, p.time.front());
    const int id = b.stander(p.pos.front(), std::atan2(v.y(), v.x()));
    scripts.emplace_back(id, std::move(p));
  }
  const World placed = b.finish({{0, 0}, local(me.pos.back())}, time_limit);

  // finish() put the local frame at the robot's (seeded) pose; replay in that frame.
  Scene scene = placed.scene();
  std::vector<PersonIntent> intents = placed.intents();
  ScenarioInfo info = placed.info();
  const Pose2 frame = scene.robot.pose;
  for (std::size_t s = 0; s < scripts.size(); ++s) {
    const int id = scripts[s].first;
    PersonIntent& in = intents[id];
    in.stationary = false;
    in.script = std::move(scripts[s].second);
    for (auto& q : in.script.pos) q = robot_to_world(frame, q);
    in.absent_at = robot_to_world(frame, Vec2(-kAbsentDistance, 2.0 * static_cast<double>(s)));
    scene.people[id].radius = kReplayedRadius;
  }
  info.reference = clip(me, span, part, t0, me.time.back(), t0);
  for (auto& q : info.reference.pos) q = robot_to_world(frame, local(q));
  info.reference_name = rec.name + " person " + std::to_string(w.person);
  // The robot is the walker at its first sample, as fast as the robot may be.
  const double v0 = path_velocity(me, t0).norm();
  scene.robot.v = std::min(v0, FollowerConfig{}.v_max);
  return World(std::move(scene), std::move(intents), std::move(info));
}

}  // namespace olivia::sim
