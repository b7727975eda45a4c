// The world: determinism by (family, seed), every family builds, social-force sanity.
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "olivia/sim/rng.hpp"
#include "olivia/sim/scenarios.hpp"
#include "olivia/sim/social_force.hpp"
#include "olivia/sim/world.hpp"

namespace olivia::sim {
namespace {

bool same_scene(const Scene& a, const Scene& b) {
  if (a.people.size() != b.people.size() || a.walls.size() != b.walls.size() ||
      a.markings.size() != b.markings.size() || a.doors.size() != b.doors.size())
    return false;
  for (std::size_t i = 0; i < a.people.size(); ++i) {
    if (a.people[i].pos != b.people[i].pos || a.people[i].vel != b.people[i].vel) return false;
    if (a.people[i].shirt.r != b.people[i].shirt.r || a.people[i].aid != b.people[i].aid) return false;
  }
  for (std::size_t i = 0; i < a.walls.size(); ++i)
    if (a.walls[i].a != b.walls[i].a || a.walls[i].b != b.walls[i].b) return false;
  return a.robot.pose.x == b.robot.pose.x && a.robot.pose.phi == b.robot.pose.phi &&
         a.goal == b.goal && a.light == b.light;
}

TEST(Rng, KnownSequenceIsPortable) {
  // mt19937_64's 10000th output is fixed by the standard; our seeding adds mix64.
  std::mt19937_64 g(5489u);
  g.discard(9999);
  EXPECT_EQ(g(), 9981545732273789042ull);
  Rng a("doorway", 3), b("doorway", 3), c("doorway", 4);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(a.next(), b.next());
  EXPECT_NE(Rng("doorway", 3).next(), c.next());
  Rng u(1);
  for (int i = 0; i < 1000; ++i) {
    const double x = u.uniform();
    ASSERT_GE(x, 0.0);
    ASSERT_LT(x, 1.0);
    const int k = u.uniform_int(2, 5);
    ASSERT_GE(k, 2);
    ASSERT_LE(k, 5);
  }
}

TEST(Scenarios, FamiliesAndSplits) {
  const auto& all = scenario_families();
  EXPECT_GE(all.size(), 10u);
  EXPECT_EQ(paper_families().size(), 4u);
  const auto train = families_in_split(FamilySplit::kTraining);
  const auto held = families_in_split(FamilySplit::kHeldOut);
  EXPECT_EQ(train.size() + held.size(), all.size());
  EXPECT_TRUE(is_held_out("queue"));
  EXPECT_TRUE(is_held_out("yield_to_vulnerable"));
  EXPECT_FALSE(is_held_out("narrow_hallway"));
  for (const auto& f : paper_families()) EXPECT_FALSE(is_held_out(f)) << f;
  EXPECT_THROW(make_world("no_such_family", 0), SimError);
  EXPECT_EQ(expand_families("paper4").size(), 4u);
  EXPECT_EQ(expand_families("doorway,queue").size(), 2u);
  EXPECT_THROW(expand_families("doorway,nope"), SimError);
}

TEST(Scenarios, DeterministicByFamilyAndSeed) {
  for (const auto& f : scenario_families()) {
    World a = make_world(f, 17), b = make_world(f, 17);
    ASSERT_TRUE(same_scene(a.scene(), b.scene())) << f;
    a.step(50);
    b.step(50);
    EXPECT_TRUE(same_scene(a.scene(), b.scene())) << f;
    const World c = make_world(f, 18);
    EXPECT_FALSE(same_scene(a.scene(), c.scene())) << f;
  }
}

TEST(Scenarios, EveryFamilyIsSane) {
  for (const auto& f : scenario_families()) {
    for (std::uint64_t seed = 0; seed < 20; ++seed) {
      const World w = make_world(f, seed);
      const Scene& s = w.scene();
      EXPECT_EQ(s.scenario, f);
      EXPECT_GE(w.info().route.size(), 2u);
      const Vec2 start(s.robot.pose.x, s.robot.pose.y);
      const double dist = (s.goal - start).norm();
      EXPECT_GT(dist, 3.0) << f << " " << seed;
      EXPECT_LT(dist, 13.0) << f << " " << seed;
      EXPECT_FALSE(robot_hits_obstacle(s.robot, w.obstacles())) << f << " " << seed;
      EXPECT_GE(s.light, 0.6);
      EXPECT_LE(s.light, 1.3);
      for (const auto& p : s.people) {
        EXPECT_GT(robot_person_gap(s.robot, p), 0.3) << f << " " << seed;
        EXPECT_GT(obstacle_distance(p.pos, w.obstacles()), 0.5 * p.radius) << f << " " << seed;
      }
      EXPECT_GT(w.info().time_limit, 10.0);
    }
  }
}

TEST(Scenarios, VisualCuesVaryBySeed) {
  // Over seeds, the camera-only cues (signs, wet floor, mobility aids, children,
  // door states) appear in some worlds and not others.
  int signs = 0, wet = 0, vulnerable = 0, closed = 0, half = 0, n = 0;
  for (const auto& f : scenario_families()) {
    for (std::uint64_t seed = 0; seed < 30; ++seed, ++n) {
      const Scene s = make_world(f, seed).scene();
      bool sg = false, wt = false, vu = false;
      for (const auto& m : s.markings) {
        sg |= m.kind == "keep_right";
        wt |= m.kind == "wet_floor";
      }
      for (const auto& p : s.people) vu |= p.vulnerable();
      for (const auto& d : s.doors) closed += d.state == DoorState::kClosed, half += d.state == DoorState::kHalfOpen;
      signs += sg, wet += wt, vulnerable += vu;
    }
  }
  EXPECT_GT(signs, n / 8);
  EXPECT_LT(signs, n / 2);
  EXPECT_GT(wet, n / 10);
  EXPECT_GT(vulnerable, n / 4);
  EXPECT_LT(vulnerable, 9 * n / 10);
  EXPECT_GT(closed, 0);
  EXPECT_GT(half, 0);
}

TEST(SocialForce, Geometry) {
  EXPECT_NEAR(segment_distance({0, 1}, {-1, 0}, {1, 0}), 1.0, 1e-12);
  EXPECT_NEAR(segment_distance({3, 0}, {-1, 0}, {1, 0}), 2.0, 1e-12);
  Object o;
  o.center = {0, 0};
  o.half_extent = {1, 0.5};
  o.yaw = 0;
  EXPECT_NEAR(box_distance({2, 0}, o), 1.0, 1e-12);
  EXPECT_NEAR(box_distance({0, 0}, o), -0.5, 1e-12);
  EXPECT_TRUE(segments_intersect({0, -1}, {0, 1}, {-1, 0}, {1, 0}));
  EXPECT_FALSE(segments_intersect({0, -1}, {0, 1}, {1, 0}, {2, 0}));
  // Repulsion points away from the other and is stronger in front.
  const Vec2 ahead = agent_repulsion({0, 0}, {1, 0}, {1, 0}, 0.5, 2.0, 0.3, 0.35, 0);
  const Vec2 behind = agent_repulsion({0, 0}, {1, 0}, {-1, 0}, 0.5, 2.0, 0.3, 0.35, 0);
  EXPECT_LT(ahead.x(), 0);
  EXPECT_GT(behind.x(), 0);
  EXPECT_GT(ahead.norm(), behind.norm());
}

// A bare corridor world with people given by the test.
World corridor_world(std::vector<Person> people, std::vector<PersonIntent> intents, double hw = 1.5) {
  Scene s;
  s.scenario = "test";
  s.walls.push_back({{-10, hw}, {20, hw}});
  s.walls.push_back({{-10, -hw}, {20, -hw}});
  s.robot.pose = {-100, 0, 0};
  s.people = std::move(people);
  ScenarioInfo info;
  info.route = {{0, 0}, {10, 0}};
  return World(std::move(s), std::move(intents), info);
}

TEST(SocialForce, PeopleReachWaypointsAndAvoidEachOther) {
  std::vector<Person> people(2);
  std::vector<PersonIntent> intents(2);
  people[0].pos = {0, 0.05};
  people[1].pos = {10, -0.05};
  people[1].id = 1;
  intents[0].waypoints = {{10, 0}};
  intents[1].waypoints = {{0, 0}};
  intents[0].desired_speed = intents[1].desired_speed = 1.2;
  World w = corridor_world(people, intents);
  w.mutable_scene().people = people;
  double min_dist = 1e9;
  for (int k = 0; k < 250; ++k) {
    w.step();
    const auto& p = w.scene().people;
    min_dist = std::min(min_dist, (p[0].pos - p[1].pos).norm());
    for (const auto& q : p) ASSERT_LT(std::abs(q.pos.y()), 1.5 - 0.5 * q.radius);
  }
  EXPECT_GT(min_dist, 0.45);  // combined radius 0.5: no more than a brush
  EXPECT_LT((w.scene().people[0].pos - Vec2(10, 0)).norm(), 0.3);
  EXPECT_LT((w.scene().people[1].pos - Vec2(0, 0)).norm(), 0.3);
}

TEST(SocialForce, NoOneWalksThroughWalls) {
  std::vector<Person> people(1);
  std::vector<PersonIntent> intents(1);
  people[0].pos = {0, 0};
  intents[0].waypoints = {{0, 5}};  // beyond the wall at y = 1.5
  intents[0].desired_speed = 1.6;
  World w = corridor_world(people, intents);
  w.mutable_scene().people = people;
  for (int k = 0; k < 200; ++k) {
    w.step();
    ASSERT_LT(w.scene().people[0].pos.y(), 1.5);
  }
}

TEST(SocialForce, PeopleAvoidTheRobot) {
  std::vector<Person> people(1);
  std::vector<PersonIntent> intents(1);
  people[0].pos = {0, 0};
  intents[0].waypoints = {{10, 0}};
  World w = corridor_world(people, intents, 2.0);
  w.mutable_scene().people = people;
  Robot r;
  r.pose = {5, 0.02, 0};
  w.set_robot(r);
  double min_gap = 1e9;
  for (int k = 0; k < 150; ++k) {
    w.step();
    min_gap = std::min(min_gap, robot_person_gap(r, w.scene().people[0]));
  }
  EXPECT_GT(min_gap, 0.1);
  EXPECT_GT(w.scene().people[0].pos.x(), 7.0);  // went round and on
}

TEST(SocialForce, ScenarioCrowdsDoNotOverlapAndGroupsStayTogether) {
  for (const auto& f : scenario_families()) {
    for (std::uint64_t seed = 0; seed < 6; ++seed) {
      World w = make_world(f, seed);
      for (int k = 0; k < 200; ++k) {
        w.step();
        const auto& p = w.scene().people;
        for (std::size_t i = 0; i < p.size(); ++i) {
          ASSERT_GT(obstacle_distance(p[i].pos, w.obstacles()), 0.5 * p[i].radius)
              << f << " seed " << seed << " t " << w.time();
          for (std::size_t j = i + 1; j < p.size(); ++j) {
            const double overlap = p[i].radius + p[j].radius - (p[i].pos - p[j].pos).norm();
            ASSERT_LT(overlap, 0.15) << f << " seed " << seed << " people " << i << "," << j;
          }
        }
        for (std::size_t g = 0; g < w.scene().groups.size(); ++g) {
          const Group& grp = w.scene().groups[g];
          for (const auto& q : p) {
            if (q.group != static_cast<int>(g)) continue;
            ASSERT_LT((q.pos - grp.center).norm(), 2.0) << f << " seed " << seed;
          }
        }
      }
    }
  }
}

TEST(SocialForce, StaticGroupsFaceTheirCentre) {
  const World w = make_world("static_groups_dynamic_people", 5);
  int checked = 0;
  for (const auto& p : w.scene().people) {
    if (p.group < 0 || w.scene().groups[p.group].moving) continue;
    const Vec2 to = w.scene().groups[p.group].center - p.pos;
    EXPECT_GT(std::cos(std::atan2(to.y(), to.x()) - p.heading), 0.8);
    ++checked;
  }
  EXPECT_GE(checked, 4);
}

TEST(SocialForce, QueueAdvances) {
  World w = make_world("queue", 3);
  ASSERT_EQ(w.queues().size(), 1u);
  const std::size_t before = w.queues()[0].members.size();
  w.step(200);  // 20 s: at least two people served
  EXPECT_LT(w.queues()[0].members.size(), before);
}

}  // namespace
}  // namespace olivia::sim
