// Replayed real walkers: the recording loader, scripted people in the world, the
// replay families (parts, seed -> walker) and ADE/FDE against the real path.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <set>

#include "olivia/sim/camera.hpp"
#include "olivia/sim/harness.hpp"
#include "olivia/sim/lidar.hpp"
#include "olivia/sim/metrics.hpp"
#include "olivia/sim/replay.hpp"
#include "olivia/sim/scenarios.hpp"
#include "test_support.hpp"

namespace olivia::sim {
namespace {

// The message of the SimError that f throws ("" when it throws none).
template <typename F>
std::string sim_error(F&& f) {
  try {
    f();
  } catch (const SimError& e) {
    return e.what();
  }
  return "";
}

const std::vector<Recording>& recordings() {
  static const std::vector<Recording> r = load_replay_recordings();
  return r;
}

TEST(ReplayLoader, ReadsTracksByPerson) {
  test::TempDir dir;
  const std::string path = (dir / "walk.txt").string();
  // Rows ordered by frame as in the data, persons interleaved; a blank line and CRLF.
  test::write_file(
      path,
      "0.0\t2.0\t1.0\t2.0\n0.0\t1.0\t5.5\t-1.25\r\n\n10.0\t2.0\t1.5\t2.0\n20.0\t2.0\t2.0\t2.5\n");
  const Recording r = load_recording(path);
  EXPECT_EQ(r.name, "walk.txt");
  ASSERT_EQ(r.tracks.size(), 2u);
  EXPECT_EQ(r.tracks[0].person, 1);
  EXPECT_EQ(r.tracks[1].person, 2);
  ASSERT_EQ(r.tracks[1].path.time.size(), 3u);
  EXPECT_NEAR(r.tracks[1].path.time[2], 0.8, 1e-12);  // frame 20 = two 0.4 s samples
  EXPECT_EQ(r.tracks[1].path.pos[2], Vec2(2.0, 2.5));
  EXPECT_EQ(r.tracks[0].path.pos[0], Vec2(5.5, -1.25));
  EXPECT_NEAR(r.tracks[1].duration(), 0.8, 1e-12);
  EXPECT_DOUBLE_EQ(r.t_first, 0.0);
  EXPECT_NEAR(r.t_last, 0.8, 1e-12);
}

TEST(ReplayLoader, BadFilesNameTheFileAndTheLine) {
  test::TempDir dir;
  const std::string good = "0\t1\t0.0\t0.0\n";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {good + "10\t1\t0.5\n", "line 2: expected 4 columns"},
      {good + "10\t1\t0.5\t0.5\t7\n", "line 2: expected 4 columns"},
      {good + "10\t1\tabc\t0.5\n", "line 2: x is not a number: 'abc'"},
      {good + "10\t1\t0.5\t1.0e\n", "line 2: y is not a number"},
      {good + "10\t1\tnan\t0.5\n", "line 2: x is not finite"},
      {good + "10\t1\t0.5\tinf\n", "line 2: y is not finite"},
      {good + "10\t1\t0.5\t1e400\n", "line 2: y is not finite"},
      {good + "10.5\t1\t0.5\t0.5\n", "line 2: frame is not a whole number"},
      {good + "10\tbob\t0.5\t0.5\n", "line 2: person id is not a number"},
      {good + "20\t1\t0.5\t0.5\n10\t1\t0.6\t0.5\n",
       "line 3: person 1's frame 10 does not come after its frame 20 (line 2)"},
      {good + "0\t1\t0.5\t0.5\n",
       "line 2: person 1's frame 0 does not come after its frame 0 (line 1)"},
      {"", "line 1: no rows (empty file)"},
      {"\n  \n", "line 3: no rows (empty file)"},
  };
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const std::string path = (dir / ("bad" + std::to_string(i) + ".txt")).string();
    test::write_file(path, cases[i].first);
    const std::string msg = sim_error([&] { load_recording(path); });
    EXPECT_NE(msg.find(path), std::string::npos) << i << ": " << msg;
    EXPECT_NE(msg.find(cases[i].second), std::string::npos) << i << ": " << msg;
  }
  const std::string missing = (dir / "no-such-file.txt").string();
  const std::string msg = sim_error([&] { load_recording(missing); });
  EXPECT_NE(msg.find(missing), std::string::npos) << msg;
  EXPECT_NE(msg.find("cannot open"), std::string::npos) << msg;
}

TEST(ReplayLoader, TheRepositoryCopiesLoad) {
  // The counts of sim/data/real-walkers/README.md.
  ASSERT_EQ(recordings().size(), 2u);
  const std::size_t people[] = {137, 118}, rows[] = {5005, 2747};
  for (std::size_t r = 0; r < 2; ++r) {
    EXPECT_EQ(recordings()[r].name, replay_recording_files()[r]);
    EXPECT_EQ(recordings()[r].tracks.size(), people[r]);
    std::size_t n = 0;
    for (const auto& t : recordings()[r].tracks) n += t.path.time.size();
    EXPECT_EQ(n, rows[r]);
  }
}

// One scripted person in an empty world: samples 0.4 s apart from t = 0.4 to 2.0.
World scripted_world() {
  Scene scene;
  scene.people.resize(1);
  PersonIntent in;
  for (int k = 1; k <= 5; ++k) {
    in.script.time.push_back(0.4 * k);
    in.script.pos.emplace_back(1.0 + 0.5 * k, 0.1 * k * k);
  }
  in.absent_at = {-1e4, 0};
  ScenarioInfo info;
  info.route = {{0, 0}, {5, 0}};
  scene.goal = {5, 0};
  return World(scene, {in}, info);
}

TEST(ReplayWorld, ScriptedPeopleFollowTheirRecordingInCopiesToo) {
  World w = scripted_world();
  const TimedPath& script = w.intents()[0].script;
  EXPECT_FALSE(w.present(0));  // t = 0, before the first sample
  EXPECT_EQ(w.scene().people[0].pos, Vec2(-1e4, 0));
  World copy;
  for (int k = 1; k <= 25; ++k) {
    w.step();
    if (k == 8) copy = w;  // the expert copies the world to roll it forward
    if (k > 8) copy.step();
    const double t = w.time();
    const Person& p = w.scene().people[0];
    if (t < 0.4 - 1e-6 || t > 2.0 + 1e-6) {
      EXPECT_FALSE(w.present(0)) << t;
      EXPECT_EQ(p.pos, Vec2(-1e4, 0)) << t;
      EXPECT_EQ(p.vel, Vec2::Zero()) << t;
      continue;
    }
    EXPECT_TRUE(w.present(0)) << t;
    EXPECT_NEAR((p.pos - path_position(script, t)).norm(), 0.0, 1e-9) << t;
    // Velocity from the track, heading along it.
    const Vec2 v = path_velocity(script, t);
    EXPECT_NEAR((p.vel - v).norm(), 0.0, 1e-9) << t;
    EXPECT_NEAR(p.heading, std::atan2(v.y(), v.x()), 1e-9) << t;
    if (k > 8) {
      EXPECT_EQ(copy.scene().people[0].pos, p.pos) << t;
      EXPECT_EQ(copy.scene().people[0].heading, p.heading) << t;
    }
  }
  // At the samples themselves the recorded positions, exactly up to rounding.
  World x = scripted_world();
  x.step(12);  // t = 1.2: the third sample
  EXPECT_NEAR((x.scene().people[0].pos - Vec2(2.5, 0.9)).norm(), 0.0, 1e-9);
}

TEST(ReplayWorld, ScriptedPeopleIgnoreTheRobot) {
  World a = scripted_world(), b = scripted_world();
  Robot r;
  r.pose = {2.0, 0.1, 0};  // right on the person's path
  b.set_robot(r);
  a.step(15);
  b.step(15);
  EXPECT_EQ(a.scene().people[0].pos, b.scene().people[0].pos);
}

TEST(ReplayWorld, SensorsDoNotSeeTheAbsent) {
  // A replay scene as the sensors see it, and the same with nobody absent in it; one
  // absent person is parked straight ahead of the camera, the worst place for it.
  World w = make_world("replay", 2);
  w.step(20);
  Scene seen = w.scene(), present = w.scene();
  present.people.clear();
  int absent = 0;
  for (std::size_t i = 0; i < seen.people.size(); ++i) {
    if (w.present(i)) {
      present.people.push_back(seen.people[i]);
    } else if (absent++ == 0) {
      const Pose2& r = seen.robot.pose;
      seen.people[i].pos = Vec2(r.x, r.y) + 1e4 * Vec2(std::cos(r.phi), std::sin(r.phi));
    }
  }
  ASSERT_GT(absent, 0);
  ASSERT_GT(present.people.size(), 0u);
  EXPECT_EQ(render_camera(seen).rgb, render_camera(present).rgb);
  const auto a = simulate_lidar(seen, {}, 5), b = simulate_lidar(present, {}, 5);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t k = 0; k < a.size(); ++k) EXPECT_EQ(a[k], b[k]) << k;
  // The control: the same person 6 m ahead shows.
  Scene near = present;
  const Pose2& r = near.robot.pose;
  near.people.push_back(near.people.front());
  near.people.back().pos = Vec2(r.x, r.y) + 6.0 * Vec2(std::cos(r.phi), std::sin(r.phi));
  EXPECT_NE(render_camera(near).rgb, render_camera(present).rgb);
  EXPECT_NE(simulate_lidar(near, {}, 5).size(), b.size());
}

class StandStill : public Planner {
 public:
  std::string name() const override { return "stand_still"; }
  double rate_hz() const override { return 5.0; }
  PlannerOutput plan(const World&) override { return {}; }
};

TEST(ReplayWorld, AbsentPeopleAreNotCollisions) {
  // The robot stands where an absent person is parked: nothing counts.
  Scene scene;
  scene.people.resize(1);
  PersonIntent in;
  in.script.time = {10.0, 10.4};  // after the episode ends
  in.script.pos = {{3, 0}, {3.5, 0}};
  in.absent_at = {0, 0};  // on top of the robot
  ScenarioInfo info;
  info.route = {{0, 0}, {5, 0}};
  info.time_limit = 2.0;
  scene.goal = {5, 0};
  HarnessConfig hc;
  hc.compare_with_expert = false;
  StandStill still;
  const EpisodeMetrics m = run_episode(World(scene, {in}, info), still, hc);
  EXPECT_FALSE(m.collision);
  EXPECT_EQ(m.psv_025, 0.0);
  EXPECT_EQ(m.psv_050, 0.0);
  EXPECT_EQ(m.min_gap, 99.0);  // nobody present
  EXPECT_TRUE(m.timeout);
  // The same person present on the robot from t = 1 s is one.
  in.script.time = {1.0, 1.4};
  in.script.pos = {{0, 0}, {0, 0.1}};
  in.absent_at = {1e4, 0};
  const EpisodeMetrics c = run_episode(World(scene, {in}, info), still, hc);
  EXPECT_TRUE(c.collision);
  EXPECT_NEAR(c.time_to_goal, 1.0, 1e-6);
}

TEST(ReplayFamilies, RegisteredOutsideEverySplit) {
  EXPECT_EQ(replay_families(), (std::vector<std::string>{"replay", "replay_train"}));
  for (const auto& f : replay_families()) {
    EXPECT_TRUE(is_family(f));
    EXPECT_TRUE(is_replay(f));
    EXPECT_FALSE(is_held_out(f));
    for (const auto& split : {FamilySplit::kTraining, FamilySplit::kHeldOut, FamilySplit::kAll}) {
      const auto fams = families_in_split(split);
      EXPECT_EQ(std::find(fams.begin(), fams.end(), f), fams.end()) << f;
    }
    const auto& all = scenario_families();
    EXPECT_EQ(std::find(all.begin(), all.end(), f), all.end()) << f;
  }
  EXPECT_FALSE(is_replay("narrow_hallway"));
  EXPECT_EQ(families_in_split(FamilySplit::kTraining).size() +
                families_in_split(FamilySplit::kHeldOut).size(),
            scenario_families().size());
  EXPECT_EQ(expand_families("replay"), (std::vector<std::string>{"replay"}));
  EXPECT_EQ(expand_families("replay_train,replay").size(), 2u);
  EXPECT_EQ(make_world("replay", 0).info().family, "replay");
}

TEST(ReplayFamilies, TrainAndTestPartsDoNotOverlapInTime) {
  for (std::size_t r = 0; r < recordings().size(); ++r) {
    const Recording& rec = recordings()[r];
    const TimeSpan train = part_span(rec, ReplayPart::kTrain),
                   test = part_span(rec, ReplayPart::kTest);
    EXPECT_DOUBLE_EQ(train.t1, test.t0);
    EXPECT_NEAR(train.t1 - rec.t_first, 0.6 * (rec.t_last - rec.t_first), 1e-9);
    EXPECT_DOUBLE_EQ(test.t1, rec.t_last);
  }
  for (const ReplayPart part : {ReplayPart::kTrain, ReplayPart::kTest}) {
    const auto walkers = eligible_walkers(recordings(), part);
    EXPECT_GT(walkers.size(), 40u);
    std::set<std::size_t> both;
    for (std::size_t i = 0; i < walkers.size(); ++i) {
      const auto& w = walkers[i];
      both.insert(w.recording);
      const Recording& rec = recordings()[w.recording];
      const TimedPath& p = rec.tracks[w.track].path;
      const double cut = part_span(rec, ReplayPart::kTrain).t1;
      if (part == ReplayPart::kTrain) {
        EXPECT_LT(p.time.back(), cut);
      } else {
        EXPECT_GE(p.time.front(), cut);
      }
      EXPECT_GE(p.time.back() - p.time.front(), 6.0 - 1e-9);
      EXPECT_GE((p.pos.back() - p.pos.front()).norm(), 4.0);
      // Every sample an episode replays lies in the walker's part.
      if (i % 8 != 0) continue;
      const World world = make_replay_world(recordings(), part, i);
      for (const auto& in : world.intents()) {
        ASSERT_TRUE(in.scripted());
        const double t0 = p.time.front();
        for (double t : in.script.time) {
          if (part == ReplayPart::kTrain) {
            EXPECT_LT(t + t0, cut);
          } else {
            EXPECT_GE(t + t0, cut - 1e-9);
          }
        }
      }
    }
    EXPECT_EQ(both.size(), 2u);  // both recordings contribute
  }
}

TEST(ReplayFamilies, SeedPicksTheWalkerDeterministically) {
  const auto walkers = eligible_walkers(recordings(), ReplayPart::kTest);
  const std::size_t n = walkers.size();
  // A fixed order: the recordings take turns, each by person id.
  ASSERT_GT(n, 4u);
  EXPECT_EQ(walkers[0].recording, 0u);
  EXPECT_EQ(walkers[1].recording, 1u);
  EXPECT_EQ(walkers[2].recording, 0u);
  EXPECT_LT(walkers[0].person, walkers[2].person);
  EXPECT_EQ(eligible_walkers(recordings(), ReplayPart::kTest).size(), n);
  for (std::uint64_t seed : {0ull, 5ull, 41ull}) {
    const World a = make_world("replay", seed), b = make_world("replay", seed);
    const World c = make_world("replay", seed + n);  // mod the number of walkers
    const ReplayWalker& w = walkers[seed % n];
    const Recording& rec = recordings()[w.recording];
    EXPECT_EQ(a.info().reference_name, rec.name + " person " + std::to_string(w.person));
    EXPECT_EQ(a.info().reference_name, b.info().reference_name);
    EXPECT_EQ(a.info().reference_name, c.info().reference_name);
    ASSERT_EQ(a.scene().people.size(), b.scene().people.size());
    for (std::size_t i = 0; i < a.scene().people.size(); ++i)
      EXPECT_EQ(a.scene().people[i].pos, b.scene().people[i].pos);
    // The robot is the walker at its first sample; the goal is its last position.
    const TimedPath& ref = a.info().reference;
    const TimedPath& real = rec.tracks[w.track].path;
    ASSERT_EQ(ref.time.size(), real.time.size());
    EXPECT_DOUBLE_EQ(ref.time.front(), 0.0);
    const Robot& robot = a.scene().robot;
    EXPECT_NEAR((Vec2(robot.pose.x, robot.pose.y) - ref.pos.front()).norm(), 0.0, 1e-9);
    EXPECT_NEAR((a.scene().goal - ref.pos.back()).norm(), 0.0, 1e-9);
    const Vec2 v = path_velocity(ref, 0.0);
    EXPECT_NEAR(robot.v, std::min(1.0, v.norm()), 1e-9);
    if (v.norm() > 0.5) {
      EXPECT_NEAR(std::cos(robot.pose.phi - std::atan2(v.y(), v.x())), 1.0, 1e-9);
    }
    EXPECT_NEAR(a.info().time_limit, 2.0 * ref.time.back() + 10.0, 1e-9);
    EXPECT_TRUE(a.scene().walls.empty());
    EXPECT_NEAR(a.info().goal_tolerance, 0.4, 1e-12);
    // The real path is a rigid motion of the recording: the same step lengths.
    for (std::size_t k = 1; k < ref.pos.size(); ++k)
      EXPECT_NEAR((ref.pos[k] - ref.pos[k - 1]).norm(), (real.pos[k] - real.pos[k - 1]).norm(),
                  1e-9);
    // Nobody present touches the robot at the start; the absent are far away.
    for (std::size_t i = 0; i < a.scene().people.size(); ++i) {
      const Person& p = a.scene().people[i];
      if (a.present(i)) {
        EXPECT_GE(robot_person_gap(robot, p), -1e-9) << i;
      } else {
        EXPECT_GT((p.pos - Vec2(robot.pose.x, robot.pose.y)).norm(), 1000.0) << i;
      }
    }
  }
  EXPECT_NE(make_world("replay", 0).info().reference_name,
            make_world("replay", 1).info().reference_name);
}

TEST(ReplayFamilies, DataDirectoryFromTheEnvironment) {
  test::TempDir dir;
  // One walker per recording, 8 s and 8 m: seed 1 is the second file's.
  std::string a, b;
  for (int k = 0; k <= 20; ++k) {
    a += std::to_string(10 * k) + "\t7\t" + std::to_string(0.4 * k) + "\t0\n";
    b += std::to_string(10 * k) + "\t9\t0\t" + std::to_string(0.4 * k) + "\n";
  }
  // Someone else in the second file, and someone outside its training part (t = 20 s).
  for (int k = 0; k <= 4; ++k)
    b += std::to_string(10 * k) + "\t10\t5\t" + std::to_string(5 + 0.1 * k) + "\n";
  test::write_file(dir / "crowds_zara03.txt", a + "500\t8\t0\t0\n");
  test::write_file(dir / "uni_examples.txt", b + "500\t8\t0\t0\n");
  ::setenv("OLIVIA_REAL_WALKERS", dir.path().c_str(), 1);
  const World w = make_world("replay_train", 1);
  const std::string missing =
      sim_error([] { make_world("replay", 0); });  // nobody in the last 40 %
  ::setenv("OLIVIA_REAL_WALKERS", (dir.path() / "nowhere").c_str(), 1);
  const std::string absent = sim_error([] { make_world("replay", 0); });
  ::unsetenv("OLIVIA_REAL_WALKERS");
  EXPECT_EQ(w.info().reference_name, "uni_examples.txt person 9");
  EXPECT_EQ(w.scene().people.size(), 1u);  // person 10 (person 8 is outside the part)
  EXPECT_NE(missing.find("no eligible walker"), std::string::npos) << missing;
  EXPECT_NE(absent.find("nowhere/crowds_zara03.txt"), std::string::npos) << absent;
}

// Drives the robot exactly along the world's reference path (set_robot every step)
// until `until` s; returns the robot's timed path and the smallest robot-person gap.
TimedPath drive_along_reference(World& w, double until, double* min_gap) {
  const TimedPath& ref = w.info().reference;
  TimedPath driven;
  Robot r = w.scene().robot;
  driven.time.push_back(0.0);
  driven.pos.emplace_back(r.pose.x, r.pose.y);
  *min_gap = 99;
  while (w.time() < until) {
    w.step();
    const Vec2 p = path_position(ref, w.time());
    r.pose.x = p.x();
    r.pose.y = p.y();
    w.set_robot(r);
    driven.time.push_back(w.time());
    driven.pos.push_back(p);
    for (std::size_t i = 0; i < w.scene().people.size(); ++i)
      if (w.present(i)) *min_gap = std::min(*min_gap, robot_person_gap(r, w.scene().people[i]));
  }
  return driven;
}

TEST(ReplayMetrics, RobotDrivenAlongTheRealPathHasZeroAde) {
  World w = make_world("replay", 7);
  const TimedPath ref = w.info().reference;
  double gap = 0;
  const TimedPath driven = drive_along_reference(w, ref.time.back() + 1.0, &gap);
  const DisplacementError e = reference_error(driven, ref);
  EXPECT_LT(e.ade, 1e-9);
  EXPECT_LT(e.fde, 1e-9);
  EXPECT_GE(gap, -1e-9);
  // Stopping halfway holds the last position: the error grows to the goal distance.
  TimedPath half;
  half.time = {0.0, ref.time.back() / 2};
  half.pos = {ref.pos.front(), path_position(ref, ref.time.back() / 2)};
  const DisplacementError h = reference_error(half, ref);
  EXPECT_NEAR(h.fde, (half.pos.back() - ref.pos.back()).norm(), 1e-9);
  EXPECT_GT(h.ade, 0.1);
}

TEST(ReplayMetrics, EveryRealPathIsCollisionFreeForTheRobot) {
  // The eligibility criterion, checked end to end in the worlds of both parts.
  for (const ReplayPart part : {ReplayPart::kTrain, ReplayPart::kTest}) {
    const std::size_t n = eligible_walkers(recordings(), part).size();
    for (std::size_t seed = 0; seed < n; ++seed) {
      World w = make_replay_world(recordings(), part, seed);
      double gap = 0;
      drive_along_reference(w, w.info().reference.time.back(), &gap);
      EXPECT_GE(gap, -1e-9) << replay_family(part) << " " << seed << " " << w.info().reference_name;
    }
  }
}

TEST(ReplayMetrics, StraightLineReferenceOnASyntheticTrack) {
  // A walker along x at 0.6 m/s for 4 s; the 1.2 m/s point reaches the goal at 2 s.
  TimedPath slow;
  for (int k = 0; k <= 4; ++k) {
    slow.time.push_back(k);
    slow.pos.emplace_back(0.6 * k, 0);
  }
  // Errors at t = 1..4: 0.6, 1.2, 0.6, 0.
  DisplacementError e = straight_line_error(slow, 1.2);
  EXPECT_NEAR(e.ade, 0.6, 1e-12);
  EXPECT_NEAR(e.fde, 0.0, 1e-12);
  // A detour: (0,0) -> (1,1) -> (2,0); the line is at (1.2, 0) at t = 1, at the goal at t = 2.
  TimedPath detour;
  detour.time = {0, 1, 2};
  detour.pos = {{0, 0}, {1, 1}, {2, 0}};
  e = straight_line_error(detour, 1.2);
  EXPECT_NEAR(e.ade, 0.5 * std::hypot(0.2, 1.0), 1e-12);
  EXPECT_NEAR(e.fde, 0.0, 1e-12);
  const auto line = straight_line_positions({0, 0}, {3, 4}, 1.0, {2.0, 3.0, 7.0, 9.0});
  EXPECT_NEAR((line[0] - Vec2(0, 0)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((line[1] - Vec2(0.6, 0.8)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((line[2] - Vec2(3, 4)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((line[3] - Vec2(3, 4)).norm(), 0.0, 1e-12);
  EXPECT_THROW(displacement_error({{0, 0}}, {}), SimError);
}

TEST(ReplayMetrics, AnEpisodeReportsAdeAndFde) {
  auto planner = make_planner("straight");
  HarnessConfig hc;
  hc.compare_with_expert = false;
  const EpisodeMetrics m = run_episode("replay", 3, *planner, hc);
  EXPECT_TRUE(m.has_reference);
  EXPECT_GT(m.ade, 0.0);
  EXPECT_LT(m.ade, 10.0);
  const EpisodeMetrics s = run_episode("narrow_hallway", 3, *planner, hc);
  EXPECT_FALSE(s.has_reference);
}

}  // namespace
}  // namespace olivia::sim
