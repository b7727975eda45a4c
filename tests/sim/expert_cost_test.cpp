// The expert's critics (sim/include/olivia/sim/expert_cost.hpp), each on its own: a
// small open world, one step placed by hand, the term's value against its weights.
#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <string>

#include "olivia/sim/expert_cost.hpp"

namespace olivia::sim {
namespace {

// An open floor with a straight 10 m route along +x and one wall at y = 2.
World open_world(Scene scene = {}) {
  scene.scenario = "test";
  scene.walls.push_back(Wall{Vec2(-5, 2), Vec2(15, 2)});
  scene.robot.pose = {0, 0, 0};
  ScenarioInfo info;
  info.family = "test";
  info.route = {Vec2(0, 0), Vec2(10, 0)};
  info.blind_corners = {Vec2(5, 0)};
  return World(scene, std::vector<PersonIntent>(scene.people.size()), info);
}

struct Fixture {
  explicit Fixture(World w, ExpertConfig c = {}) : world(std::move(w)), cfg(c) {
    ctx.world = &world;
    ctx.cfg = &cfg;
    ctx.length = 10;
  }
  CostStep at(double x, double y, double v = 0.5) const {
    CostStep st;
    st.p = Vec2(x, y);
    st.v = v;
    st.d = y;
    st.s = x;
    st.people = &world.scene().people;
    return st;
  }
  World world;
  ExpertConfig cfg;
  CostContext ctx;
};

Person person_at(double x, double y) {
  Person p;
  p.pos = Vec2(x, y);
  p.walking = false;
  return p;
}

TEST(ExpertCost, CriticsAreNamedOnceInSummingOrder) {
  const auto& critics = expert_critics();
  std::set<std::string> names;
  for (const auto& c : critics) names.insert(std::string(c.name));
  EXPECT_EQ(names.size(), critics.size());
  EXPECT_EQ(critics.size(), 8u);
  EXPECT_EQ(critics.front().name, "obstacles");
  EXPECT_EQ(critics.back().name, "keep_right");
}

TEST(ExpertCost, ObstaclesRejectTheWallAndGradeTheApproach) {
  Fixture f(open_world());
  const double rr = f.world.scene().robot.radius;
  EXPECT_EQ(critic_obstacles(f.at(1, 0), f.ctx), 0.0);  // 2 m from the wall
  const double near = critic_obstacles(f.at(1, 2 - rr - 0.2), f.ctx);  // 0.2 m edge to wall
  const double d = f.cfg.weights.obstacle_near_distance;
  ASSERT_GT(d, 0.2);
  EXPECT_NEAR(near, f.cfg.weights.obstacle_near * (d - 0.2) / d, 1e-9);
  EXPECT_GE(critic_obstacles(f.at(1, 2 - rr), f.ctx), f.cfg.weights.obstacle_hit);  // touching
  f.cfg.weights.obstacle_near *= 2;  // the weight is the one place the term's scale lives
  EXPECT_NEAR(critic_obstacles(f.at(1, 2 - rr - 0.2), f.ctx), 2 * near, 1e-9);
}

TEST(ExpertCost, PeopleContactSpaceAndVulnerability) {
  Scene s;
  s.people.push_back(person_at(3, 0));
  Fixture f(open_world(s));
  EXPECT_EQ(critic_people(f.at(-3, 0), f.ctx), 0.0);  // 6 m away: out of reach
  EXPECT_GE(critic_people(f.at(3, 0), f.ctx), f.cfg.weights.person_contact);
  const double adult = critic_people(f.at(2, 0), f.ctx);  // 0.45 m edge to edge
  EXPECT_GT(adult, 0.0);
  EXPECT_LT(adult, f.cfg.weights.person_contact);
  f.world.mutable_scene().people[0].child = true;
  const double child = critic_people(f.at(2, 0), f.ctx);
  EXPECT_GT(child, adult);
  // without the camera's cues a child is a person like any other (standing: no facing either)
  f.cfg.use_visual_cues = false;
  EXPECT_NEAR(critic_people(f.at(2, 0), f.ctx), adult, 1e-12);
}

TEST(ExpertCost, PassingSomeoneOnOurLineOnTheirLeft) {
  Scene s;
  Person walker = person_at(3, 0);
  walker.vel = Vec2(1.0, 0);  // walking our way
  walker.walking = true;
  s.people.push_back(walker);
  Fixture f(open_world(s));
  // to their right (y < 0 of someone walking +x) costs the pass_on_left term, to their left not
  const double right = critic_people(f.at(3, -1.0), f.ctx), left = critic_people(f.at(3, 1.0), f.ctx);
  f.cfg.weights.pass_on_left = 0;
  EXPECT_GT(right - critic_people(f.at(3, -1.0), f.ctx), 0.0);
  EXPECT_NEAR(left, critic_people(f.at(3, 1.0), f.ctx), 1e-12);
}

TEST(ExpertCost, GroupsAreGoneAroundNotThrough) {
  Scene s;
  s.groups.push_back(Group{0, false, Vec2(4, 0), 0.8});
  for (double y : {-0.5, 0.5}) {
    Person p = person_at(4, y);
    p.group = 0;
    s.people.push_back(p);
  }
  Fixture f(open_world(s));
  EXPECT_GE(critic_groups(f.at(4, 0), f.ctx), f.cfg.weights.group_inside);
  EXPECT_EQ(critic_groups(f.at(4, -1.9), f.ctx), 0.0);  // 0.85 m outside the circle's edge
  f.cfg.use_visual_cues = false;  // a static group is recognised by the camera only
  EXPECT_EQ(critic_groups(f.at(4, 0), f.ctx), 0.0);
}

TEST(ExpertCost, QueuesAreNotCut) {
  Scene s;
  s.people = {person_at(4, -0.5), person_at(4, 0.5)};
  Fixture f(open_world(s));
  QueueSpec q;
  q.members = {0, 1};
  f.world.queues().push_back(q);
  EXPECT_EQ(critic_queues(f.at(4, 0), f.ctx), f.cfg.weights.queue_cut);
  EXPECT_EQ(critic_queues(f.at(6, 0), f.ctx), 0.0);
  f.cfg.use_visual_cues = false;
  EXPECT_EQ(critic_queues(f.at(4, 0), f.ctx), 0.0);
}

TEST(ExpertCost, WetFloorAndSlowZone) {
  Scene s;
  s.markings.push_back(Marking{"wet_floor", Vec2(3, 0)});
  s.markings.push_back(Marking{"slow_zone", Vec2(8, 0)});
  Fixture f(open_world(s));
  EXPECT_EQ(critic_markings(f.at(3, 0), f.ctx), f.cfg.weights.wet_floor);  // deep inside
  EXPECT_EQ(critic_markings(f.at(3, 1.5), f.ctx), 0.0);
  EXPECT_NEAR(critic_markings(f.at(8, 0, 1.0), f.ctx), f.cfg.weights.slow_zone * 0.25, 1e-9);
  EXPECT_EQ(critic_markings(f.at(8, 0, 0.4), f.ctx), 0.0);
  f.cfg.use_visual_cues = false;
  EXPECT_EQ(critic_markings(f.at(3, 0), f.ctx), 0.0);
}

TEST(ExpertCost, BlindCornerSpeed) {
  Fixture f(open_world());
  const double v = 1.0, limit = f.cfg.blind_corner_speed;
  EXPECT_NEAR(critic_blind_corners(f.at(5, 0, v), f.ctx), f.cfg.weights.blind_corner * (v - limit) * (v - limit), 1e-12);
  EXPECT_EQ(critic_blind_corners(f.at(5, 0, limit - 0.05), f.ctx), 0.0);
  EXPECT_EQ(critic_blind_corners(f.at(9, 0, v), f.ctx), 0.0);  // 4 m away, outside the radius
}

TEST(ExpertCost, DoorwaysGiveWayToPeopleComingThrough) {
  Scene s;
  s.doors.push_back(Door{Vec2(5, -0.5), Vec2(5, 0.5)});
  Person p = person_at(6, 0);
  p.vel = Vec2(-1, 0);
  s.people.push_back(p);
  Fixture f(open_world(s));
  EXPECT_EQ(critic_doorways(f.at(4.5, 0), f.ctx), f.cfg.weights.doorway);
  EXPECT_EQ(critic_doorways(f.at(2, 0), f.ctx), 0.0);
  f.world.mutable_scene().people[0].vel = Vec2::Zero();  // standing, not coming through
  EXPECT_EQ(critic_doorways(f.at(4.5, 0), f.ctx), 0.0);
}

TEST(ExpertCost, KeepRightLeftCostsMoreThanRightAndASignMore) {
  Fixture f(open_world());
  f.ctx.d_pref = -0.15;
  const double left = critic_keep_right(f.at(2, -0.15 + 0.5), f.ctx);
  const double right = critic_keep_right(f.at(2, -0.15 - 0.5), f.ctx);
  EXPECT_NEAR(left, f.cfg.weights.keep_right * 0.25, 1e-12);
  EXPECT_NEAR(right, f.cfg.weights.keep_right_to_the_right * left, 1e-12);
  EXPECT_EQ(critic_keep_right(f.at(2, -0.15), f.ctx), 0.0);
  EXPECT_EQ(critic_keep_right(f.at(10, 0.5), f.ctx), 0.0);  // at the goal: no lane
  f.ctx.keep_right_sign = true;
  EXPECT_NEAR(critic_keep_right(f.at(2, -0.15 + 0.5), f.ctx), f.cfg.weights.keep_right_sign * 0.25, 1e-12);
}

TEST(ExpertCost, ProgressAndHysteresis) {
  Fixture f(open_world());
  EXPECT_NEAR(progress_reward(1, Vec2(1, 0), 3, Vec2(3, 0), f.ctx), 2 * f.cfg.weights.progress, 1e-12);
  // over the last 1.5 m: straight at the goal
  EXPECT_NEAR(progress_reward(9, Vec2(9, 1), 9, Vec2(9, 0), f.ctx),
              f.cfg.weights.progress * (std::sqrt(2.0) - 1.0), 1e-12);
  EXPECT_EQ(hysteresis_cost(0.5, 1.0, nullptr, f.cfg.weights), 0.0);
  ExpertPlan prev;
  prev.target_offset = 0.0;
  prev.speed = 0.5;
  EXPECT_NEAR(hysteresis_cost(0.5, 1.0, &prev, f.cfg.weights),
              0.5 * f.cfg.weights.hysteresis_offset + 0.5 * f.cfg.weights.hysteresis_speed, 1e-12);
}

}  // namespace
}  // namespace olivia::sim
