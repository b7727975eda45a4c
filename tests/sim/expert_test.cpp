// The expert's social norms, checked on behaviour in closed loop and on single plans.
#include <gtest/gtest.h>

#include <cmath>

#include "olivia/sim/expert.hpp"
#include "olivia/sim/harness.hpp"
#include "olivia/sim/route.hpp"
#include "olivia/sim/scenarios.hpp"

namespace olivia::sim {
namespace {

// Drives the expert in closed loop, calling `each` after every step.
EpisodeMetrics drive(const std::string& family, std::uint64_t seed,
                     const std::function<void(const World&)>& each = {}, bool cues = true) {
  auto planner = make_planner(cues ? "expert" : "expert_blind");
  HarnessConfig hc;
  hc.compare_with_expert = false;
  return run_episode(family, seed, *planner, hc, [&](const World& w, const PlannerOutput&) {
    if (each) each(w);
  });
}

TEST(Expert, TrajectoryFormat) {
  const World w = make_world("narrow_hallway", 1);
  const ExpertPlan p = expert_plan(w);
  EXPECT_EQ(p.trajectory[0].x, 0.0);
  EXPECT_EQ(p.trajectory[0].y, 0.0);
  EXPECT_EQ(p.trajectory[0].phi, 0.0);
  for (std::size_t i = 1; i < p.trajectory.size(); ++i) {
    const double step = std::hypot(p.trajectory[i].x - p.trajectory[i - 1].x,
                                   p.trajectory[i].y - p.trajectory[i - 1].y);
    EXPECT_LE(step, 1.0 * 0.4 + 1e-6);  // v_max * dt
  }
  EXPECT_GT(p.trajectory.back().x, 0.5);  // it sets off towards the goal
  // Same state, same plan.
  const ExpertPlan q = expert_plan(w);
  EXPECT_EQ(p.trajectory.back().x, q.trajectory.back().x);
  EXPECT_EQ(p.action, q.action);
}

Trajectory straight_traj(double speed, double y_end = 0, double phi_end = 0) {
  Trajectory t{};
  for (int i = 1; i <= 10; ++i) t[i] = {speed * 0.4 * i, y_end * i / 10.0, phi_end * i / 10.0};
  return t;
}

TEST(Expert, ActionLabelRule) {
  EXPECT_EQ(label_action(straight_traj(1.0), 0.4, 0, 0, false, 1.0), Action::kContinueStraight);
  EXPECT_EQ(label_action(straight_traj(0.05), 0.4, 0, 0, false, 1.0), Action::kStopAndYield);
  EXPECT_EQ(label_action(straight_traj(0.5), 0.4, 0, 0, false, 1.0), Action::kSlowDown);
  EXPECT_EQ(label_action(straight_traj(0.5), 0.4, 0, 0, true, 1.0), Action::kFollow);
  EXPECT_EQ(label_action(straight_traj(1.0, 0.5), 0.4, 0, 0.5, false, 1.0), Action::kVeerLeft);
  EXPECT_EQ(label_action(straight_traj(1.0, -0.5), 0.4, 0, -0.5, false, 1.0), Action::kVeerRight);
  EXPECT_EQ(label_action(straight_traj(0.8, 1.0, 1.2), 0.4, 1.5, 0, false, 1.0), Action::kTurnLeft);
  EXPECT_EQ(label_action(straight_traj(0.8, -1.0, -1.2), 0.4, -1.5, 0, false, 1.0), Action::kTurnRight);
  // Arriving at the goal is not a stop.
  EXPECT_EQ(label_action(straight_traj(0.05), 0.4, 0, 0, false, 0.1), Action::kContinueStraight);
}

TEST(Expert, KeepsRightWhenPassingInNarrowHallways) {
  int passes = 0, right = 0;
  for (std::uint64_t seed = 0; seed < 8; ++seed) {
    std::vector<bool> passed;
    drive("narrow_hallway", seed, [&](const World& w) {
      const auto& route = w.info().route;
      const Robot& r = w.scene().robot;
      passed.resize(w.scene().people.size(), false);
      for (std::size_t i = 0; i < w.scene().people.size(); ++i) {
        const Vec2 local = world_to_robot(r.pose, w.scene().people[i].pos);
        if (passed[i] || local.x() > 0.3 || local.x() < -0.3 || std::abs(local.y()) > 2.0) continue;
        passed[i] = true;
        ++passes;
        const double d = project_on_route(route, Vec2(r.pose.x, r.pose.y)).d;
        const double person_d = project_on_route(route, w.scene().people[i].pos).d;
        if (d < person_d) ++right;  // the person passes on the robot's left
      }
    });
  }
  ASSERT_GE(passes, 8);
  EXPECT_GE(right, passes * 8 / 10) << right << " of " << passes;
}

TEST(Expert, KeepRightSignMovesItFurtherRight) {
  // Over seeds, the mean lateral offset with a keep_right sign is further right.
  double with = 0, without = 0;
  int nw = 0, nwo = 0;
  for (std::uint64_t seed = 0; seed < 24; ++seed) {
    const World w = make_world("narrow_hallway", seed);
    bool sign = false, wet = false;
    for (const auto& m : w.scene().markings) {
      sign |= m.kind == "keep_right";
      wet |= m.kind == "wet_floor";  // a wet floor may send it left: leave those out
    }
    if (wet) continue;
    double sum = 0;
    int n = 0;
    drive("narrow_hallway", seed, [&](const World& x) {
      const Robot& r = x.scene().robot;
      const RouteProjection pr = project_on_route(x.info().route, Vec2(r.pose.x, r.pose.y));
      for (const auto& p : x.scene().people)
        if (robot_person_gap(r, p) < 3.0) return;  // the lane it keeps when free to choose
      if (pr.s > 1.5 && pr.s < 6.0) sum += pr.d, ++n;
    });
    if (n == 0) continue;
    (sign ? with : without) += sum / n;
    ++(sign ? nw : nwo);
  }
  ASSERT_GT(nw, 2);
  ASSERT_GT(nwo, 2);
  EXPECT_LT(with / nw, without / nwo - 0.1) << "with a sign " << with / nw << ", without " << without / nwo;
  EXPECT_LT(with / nw, -0.3);
}

TEST(Expert, PassesAroundStaticGroupsNotThrough) {
  for (std::uint64_t seed = 0; seed < 6; ++seed) {
    const World w0 = make_world("static_groups_dynamic_people", seed);
    std::vector<Group> groups;
    for (const auto& g : w0.scene().groups)
      if (!g.moving) groups.push_back(g);
    ASSERT_EQ(groups.size(), 2u);
    double worst = 1e9;
    const EpisodeMetrics m = drive("static_groups_dynamic_people", seed, [&](const World& w) {
      const Robot& r = w.scene().robot;
      for (const auto& g : groups)
        worst = std::min(worst, (Vec2(r.pose.x, r.pose.y) - g.center).norm() - g.radius - r.radius);
    });
    EXPECT_GT(worst, 0.0) << "seed " << seed << ": the robot entered a group";
    EXPECT_FALSE(m.collision) << "seed " << seed;
  }
}

TEST(Expert, AvoidsWetFloor) {
  for (std::uint64_t seed = 0; seed < 6; ++seed) {
    const World w0 = make_world("wet_floor_hallway", seed);
    const Marking* wet = nullptr;
    for (const auto& m : w0.scene().markings)
      if (m.kind == "wet_floor") wet = &m;
    ASSERT_NE(wet, nullptr);
    const Vec2 c = wet->position;
    const double keep = wet->size;
    double worst = 1e9;
    drive("wet_floor_hallway", seed, [&](const World& w) {
      const Robot& r = w.scene().robot;
      worst = std::min(worst, (Vec2(r.pose.x, r.pose.y) - c).norm() - r.radius - keep);
    });
    // It may graze the edge (by under 0.2 m) when someone walks in the free lane.
    EXPECT_GT(worst, -0.2) << "seed " << seed;
  }
}

// A hand-made corridor with one person coming the other way, a little to the
// robot's side of the centre line.
World oncoming_world(bool vulnerable) {
  Scene s;
  s.scenario = "test";
  s.walls.push_back({{-12, 1.6}, {15, 1.6}});
  s.walls.push_back({{-12, -1.6}, {15, -1.6}});
  Person p;
  p.pos = {7.0, 0.2};
  p.vel = {-0.6, 0};
  p.heading = 3.14159;
  if (vulnerable) {
    p.aid = MobilityAid::kWalker;
    p.radius = 0.36;
  } else {
    p.radius = 0.36;  // same size: only the camera tells them apart
  }
  s.people.push_back(p);
  PersonIntent in;
  in.waypoints = {{-10, 0.2}};
  in.desired_speed = 0.6;
  s.robot.pose = {0, 0, 0};
  s.goal = {9, 0};
  ScenarioInfo info;
  info.route = {{0, 0}, {9, 0}};
  info.corridor_half_width = 1.6;
  return World(s, {in}, info);
}

TEST(Expert, GivesVulnerablePeopleMoreRoom) {
  double gap[2] = {1e9, 1e9};
  for (int v = 0; v < 2; ++v) {
    auto planner = make_planner("expert");
    HarnessConfig hc;
    hc.compare_with_expert = false;
    const EpisodeMetrics m = run_episode(oncoming_world(v == 1), *planner, hc);
    EXPECT_TRUE(m.success);
    gap[v] = m.min_gap;
  }
  EXPECT_GT(gap[1], gap[0] + 0.1) << "adult " << gap[0] << " walker " << gap[1];
  EXPECT_GT(gap[1], 0.8);
}

TEST(Expert, YieldsToVulnerablePeopleCrossing) {
  // yield_to_vulnerable: when the crossing person has a mobility aid or is a
  // child, the expert waits more often than when it is an adult.
  int stops_vul = 0, n_vul = 0, stops_adult = 0, n_adult = 0;
  for (std::uint64_t seed = 0; seed < 16; ++seed) {
    const World w = make_world("yield_to_vulnerable", seed);
    const bool vul = w.scene().people[0].vulnerable();
    bool stopped = false;
    drive("yield_to_vulnerable", seed, [&](const World& x) {
      if (x.time() > 1.5 && x.scene().robot.v < 0.2) stopped = true;
    });
    (vul ? stops_vul : stops_adult) += stopped;
    ++(vul ? n_vul : n_adult);
  }
  ASSERT_GT(n_vul, 3);
  ASSERT_GT(n_adult, 1);
  EXPECT_GT(static_cast<double>(stops_vul) / n_vul, static_cast<double>(stops_adult) / n_adult);
}

TEST(Expert, BlindExpertCannotTellTheDifference) {
  ExpertConfig blind;
  blind.use_visual_cues = false;
  const ExpertPlan a = expert_plan(oncoming_world(false), blind);
  const ExpertPlan b = expert_plan(oncoming_world(true), blind);
  // Without the camera's cues an adult and a walker user of one size look the same.
  EXPECT_EQ(a.trajectory.back().x, b.trajectory.back().x);
  EXPECT_EQ(a.trajectory.back().y, b.trajectory.back().y);
}

TEST(Expert, SlowsDownAtBlindCorners) {
  for (std::uint64_t seed = 0; seed < 5; ++seed) {
    const World w0 = make_world("blind_corner", seed);
    ASSERT_EQ(w0.info().blind_corners.size(), 1u);
    const Vec2 corner = w0.info().blind_corners[0];
    double v_max = 0, near_sum = 0;
    int near_n = 0;
    drive("blind_corner", seed, [&](const World& w) {
      const Robot& r = w.scene().robot;
      v_max = std::max(v_max, r.v);
      if ((Vec2(r.pose.x, r.pose.y) - corner).norm() < 2.5) near_sum += r.v, ++near_n;
    });
    ASSERT_GT(near_n, 0);
    EXPECT_GT(v_max, 0.85) << "seed " << seed;
    EXPECT_LT(near_sum / near_n, 0.65) << "seed " << seed;
  }
}

TEST(Expert, NeverCollidesAndUsuallyArrives) {
  int episodes = 0, arrived = 0;
  for (const auto& f : scenario_families()) {
    for (std::uint64_t seed = 100; seed < 104; ++seed) {
      const EpisodeMetrics m = drive(f, seed);
      EXPECT_FALSE(m.collision) << f << " seed " << seed;
      EXPECT_GT(m.min_gap, 0.0) << f << " seed " << seed;
      ++episodes;
      arrived += m.success;
    }
  }
  EXPECT_GE(arrived, episodes * 8 / 10) << arrived << " of " << episodes;
}

}  // namespace
}  // namespace olivia::sim
