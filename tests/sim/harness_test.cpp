// The closed-loop harness, the follower, the planner registry and the baselines.
#include <gtest/gtest.h>

#include <cmath>

#include "olivia/sim/baselines.hpp"
#include "olivia/sim/harness.hpp"
#include "olivia/sim/scenarios.hpp"

namespace olivia::sim {
namespace {

TEST(Harness, LimitsAndUnicycle) {
  Robot r;
  FollowerConfig cfg;
  const Command c = limit_command({5.0, 5.0}, r, 0.1, cfg);
  EXPECT_NEAR(c.v, 0.1, 1e-12);      // a_max * dt from standstill
  EXPECT_NEAR(c.omega, 0.3, 1e-12);  // alpha_max * dt
  const Robot moved = integrate_unicycle(r, {1.0, 0.0}, 0.5);
  EXPECT_NEAR(moved.pose.x, 0.5, 1e-12);
  EXPECT_NEAR(moved.pose.y, 0.0, 1e-12);
}

TEST(Harness, FollowerTracksAStraightPlan) {
  Trajectory plan{};
  for (int i = 1; i <= 10; ++i) plan[i] = {0.32 * i, 0, 0};  // 0.8 m/s
  Robot r;
  r.pose = {0, 0.2, 0};  // starts 0.2 m to the left of the plan
  FollowerConfig cfg;
  for (int k = 0; k < 40; ++k) {
    const Command c = follow_trajectory(plan, 0.4, Pose2{}, 0.1 * k, r, 0.1, cfg);
    ASSERT_LE(c.v, cfg.v_max + 1e-9);
    ASSERT_LE(std::abs(c.omega), cfg.omega_max + 1e-9);
    r = integrate_unicycle(r, c, 0.1);
  }
  EXPECT_NEAR(r.pose.y, 0.0, 0.1);
  EXPECT_NEAR(r.pose.x, 3.2, 0.5);
}

class StandStill : public Planner {
 public:
  std::string name() const override { return "stand_still"; }
  double rate_hz() const override { return 2.0; }
  PlannerOutput plan(const World&) override { return {}; }
};

TEST(Harness, RegistryAcceptsNewPlanners) {
  EXPECT_THROW(make_planner("no_such_planner"), SimError);
  register_planner("stand_still", [](const PlannerOptions&) { return std::make_unique<StandStill>(); });
  auto p = make_planner("stand_still");
  const EpisodeMetrics m = run_episode("narrow_hallway", 0, *p);
  EXPECT_FALSE(m.success);
  EXPECT_TRUE(m.timeout || m.collision);
  EXPECT_GT(m.plans, 0);
  for (const auto& n : {"expert", "expert_blind", "straight", "dwa_social", "cv_dwa", "social_force"}) {
    const auto names = planner_names();
    EXPECT_NE(std::find(names.begin(), names.end(), n), names.end()) << n;
  }
}

// Drives straight ahead at 0.8 m/s whatever the route does.
class StraightAhead : public Planner {
 public:
  std::string name() const override { return "straight_ahead"; }
  double rate_hz() const override { return 2.0; }
  PlannerOutput plan(const World&) override {
    PlannerOutput out;
    for (int i = 1; i < static_cast<int>(out.trajectory.size()); ++i) out.trajectory[i] = {0.32 * i, 0, 0};
    return out;
  }
};

TEST(Harness, SaysWhatARobotCollidedWithAndWhere) {
  // blind_corner turns after 5-7 m: straight ahead runs into the far wall there
  // unless someone coming round the corner is hit first.
  int walls = 0;
  for (std::uint64_t seed = 0; seed < 6; ++seed) {
    StraightAhead p;
    const EpisodeMetrics m = run_episode("blind_corner", seed, p);
    ASSERT_TRUE(m.collision) << seed;
    ASSERT_TRUE(m.collided_with == "obstacle" || m.collided_with == "person") << m.collided_with;
    EXPECT_GT(m.collision_time, 0);
    if (m.collided_with == "obstacle") {
      ++walls;
      EXPECT_LE(m.min_obstacle_gap, 0.0) << seed;
      EXPECT_GT(m.collision_s, 4.0) << seed;      // at or past the corner
      EXPECT_LT(m.collision_s, 9.0) << seed;
    } else {
      EXPECT_LT(m.min_gap, 0.0) << seed;
    }
  }
  EXPECT_GE(walls, 3);
  auto expert = make_planner("expert");
  const EpisodeMetrics e = run_episode("blind_corner", 0, *expert);
  EXPECT_TRUE(e.success);
  EXPECT_TRUE(e.collided_with.empty());
  EXPECT_GT(e.min_obstacle_gap, 0.0);
  EXPECT_LT(e.min_obstacle_gap, 1.5);  // a corridor: walls are always near
}

TEST(Harness, EveryBaselineRunsAnEpisode) {
  for (const auto& name : {"straight", "dwa_social", "cv_dwa", "social_force", "expert_blind"}) {
    auto p = make_planner(name);
    const EpisodeMetrics m = run_episode("doorway", 2, *p);
    EXPECT_EQ(m.planner, name);
    EXPECT_GT(m.plans, 0) << name;
    EXPECT_GT(m.time_to_goal, 0) << name;
    EXPECT_TRUE(m.success || m.collision || m.timeout) << name;
  }
}

TEST(Harness, ExpertIsBetterThanTheBaselinesOnAverage) {
  struct Sum {
    double psv = 0, mse = 0, fail = 0;
  };
  std::map<std::string, Sum> sums;
  const std::vector<std::string> planners = {"expert", "straight", "cv_dwa", "social_force"};
  for (const auto& name : planners) {
    for (const auto& f : paper_families()) {
      for (std::uint64_t seed = 0; seed < 2; ++seed) {
        auto p = make_planner(name);
        const EpisodeMetrics m = run_episode(f, seed, *p);
        sums[name].psv += m.psv_025 + m.psv_050;
        sums[name].mse += m.mse;
        sums[name].fail += !m.success;
      }
    }
  }
  EXPECT_LT(sums["expert"].mse, 1e-9);  // it is the reference
  for (const auto& name : planners) {
    if (name == "expert") continue;
    EXPECT_LT(sums["expert"].psv, sums[name].psv) << name;
    EXPECT_GT(sums[name].mse / 8, 0.05) << name;
    EXPECT_LE(sums["expert"].fail, sums[name].fail + 1) << name;
  }
}

TEST(Harness, VisualCuesMatter) {
  // The expert without camera-only cues departs from the expert measurably.
  auto blind = make_planner("expert_blind");
  double mse = 0;
  int n = 0;
  for (const auto& f : {"narrow_hallway", "wet_floor_hallway", "yield_to_vulnerable", "queue"}) {
    for (std::uint64_t seed = 0; seed < 2; ++seed, ++n) mse += run_episode(f, seed, *blind).mse;
  }
  EXPECT_GT(mse / n, 0.02);
}

}  // namespace
}  // namespace olivia::sim
