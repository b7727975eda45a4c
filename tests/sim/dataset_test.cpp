// Tests for sim/src/dataset.cpp: a small data set is written, read back, has the
// manifest keys of ARCHITECTURE.md, and is identical for any thread count; DAgger
// rollouts (another planner drives, the expert labels) and the goal definition.
#include "olivia/sim/dataset.hpp"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "olivia/model/lidar_io.hpp"
#include "olivia/sim/route.hpp"
#include "olivia/sim/scenarios.hpp"
#include "test_support.hpp"

namespace olivia::sim {
namespace {

DatasetConfig small(const std::filesystem::path& out, int threads) {
  DatasetConfig c;
  c.out = out;
  c.families = {"narrow_hallway", "doorway"};
  c.episodes = 4;
  c.frames_per_episode = 2;
  c.seed = 11;
  c.threads = threads;
  c.camera.width = 64;
  c.camera.height = 48;
  return c;
}

TEST(Dataset, WritesAndReadsBack) {
  test::TempDir dir;
  DatasetProgress progress;
  const auto summary = generate_dataset(small(dir.path(), 2), &progress);
  EXPECT_EQ(summary.episodes, 4);
  EXPECT_EQ(progress.episodes_done.load(), 4);
  EXPECT_GT(summary.samples, 0);
  EXPECT_EQ(progress.samples_done.load(), summary.samples);
  const auto samples = read_manifest(dir.path());
  ASSERT_EQ(static_cast<int>(samples.size()), summary.samples);
  // Every line has the keys of ARCHITECTURE.md.
  const std::string first_line = test::read_file(dir / "manifest.jsonl").substr(0, test::read_file(dir / "manifest.jsonl").find('\n'));
  const auto j = nlohmann::json::parse(first_line);
  for (const char* k : {"id", "scenario", "seed", "split", "image", "lidar", "goal", "expert", "action",
                        "caption_long", "caption_short"})
    EXPECT_TRUE(j.contains(k)) << k;
  for (const auto& s : samples) {
    EXPECT_TRUE(s.scenario == "narrow_hallway" || s.scenario == "doorway");
    EXPECT_EQ(s.split, "train");
    EXPECT_EQ(action_from_caption(s.caption_long), action_from_name(s.action)) << s.caption_long;
    EXPECT_DOUBLE_EQ(s.expert[0].x, 0.0);
    const auto im = decode_image(test::read_file(dir / s.image));
    EXPECT_EQ(im.width, 64);
    EXPECT_EQ(im.height, 48);
    const auto cloud = model::read_pcd(dir / s.lidar);
    EXPECT_GT(cloud.size(), 100u);
  }
  // A second run into the same directory is refused.
  EXPECT_THROW(generate_dataset(small(dir.path(), 1)), SimError);
}

TEST(Dataset, SameOutputForAnyThreadCount) {
  test::TempDir a, b;
  generate_dataset(small(a.path(), 1));
  generate_dataset(small(b.path(), 2));
  const std::string ma = test::read_file(a / "manifest.jsonl");
  EXPECT_EQ(ma, test::read_file(b / "manifest.jsonl"));
  for (const auto& s : read_manifest(a.path())) {
    EXPECT_EQ(test::read_file(a / s.image), test::read_file(b / s.image)) << s.image;
    EXPECT_EQ(test::read_file(a / s.lidar), test::read_file(b / s.lidar)) << s.lidar;
  }
}

TEST(Dataset, ManifestErrorsNameTheLine) {
  test::TempDir dir;
  test::write_file(dir / "manifest.jsonl", "{\"id\": \"x\", \"image\": \"i.png\"}\n{\"id\": \"y\"}\n");
  try {
    read_manifest(dir.path(), false);
    FAIL() << "no error";
  } catch (const SimError& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kCorrupt);
    EXPECT_NE(std::string(e.what()).find("line 2"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("image"), std::string::npos) << e.what();
  }
  EXPECT_THROW(read_manifest(dir.path(), true), SimError);  // i.png does not exist
  EXPECT_THROW(parse_dataset_split("nope"), SimError);
  EXPECT_EQ(parse_dataset_split("novel"), DatasetSplit::kHeldOut);
}

TEST(Dataset, SplitsUseDisjointSeeds) {
  test::TempDir a, b;
  auto ca = small(a.path(), 2), cb = small(b.path(), 2);
  ca.episodes = cb.episodes = 2;
  ca.frames_per_episode = cb.frames_per_episode = 1;
  cb.split = DatasetSplit::kVal;
  generate_dataset(ca);
  generate_dataset(cb);
  const auto sa = read_manifest(a.path()), sb = read_manifest(b.path());
  for (const auto& x : sa)
    for (const auto& y : sb) EXPECT_NE(x.seed, y.seed);
  EXPECT_EQ(sb.front().split, "val");
}

TEST(Dataset, TheGoalHeadingIsTheRoutesLastDirection) {
  const Pose2 robot{1, 1, 0.5};
  // An L-shaped route ending northwards: the goal heading is +pi/2 in the world.
  const std::vector<Vec2> route = {{0, 0}, {4, 0}, {4, 3}};
  const auto g = goal_in_robot_frame(robot, route.back(), route);
  const Vec2 local = world_to_robot(robot, route.back());
  EXPECT_NEAR(g[0], local.x(), 1e-12);
  EXPECT_NEAR(g[1], local.y(), 1e-12);
  EXPECT_NEAR(g[2], 3.14159265358979 / 2 - 0.5, 1e-9);
  // A route without length: the bearing to the goal.
  const auto b = goal_in_robot_frame(robot, {4, 3}, {{4, 3}});
  EXPECT_NEAR(b[2], std::atan2(local.y(), local.x()), 1e-9);
}

TEST(Dataset, DrivenRolloutsLabelTheStatesTheDriverVisits) {
  const std::string family = "static_groups_dynamic_people";
  const std::uint64_t seed = 3;
  const auto route = make_world(family, seed).info().route;
  auto straight = make_planner("straight");
  const auto driven = rollout_episode_driven(family, seed, 1000, 0.4, *straight, 0.0);
  const auto expert = rollout_episode(family, seed, 1000, 0.4);
  ASSERT_GT(driven.size(), 3u);
  double max_apart = 0;
  for (std::size_t i = 0; i < driven.size(); ++i) {
    const auto& f = driven[i];
    // One frame every plan_dt, each labelled from the state reached.
    EXPECT_NEAR(f.scene.time, 0.4 * static_cast<double>(i + 1), 1e-6);
    EXPECT_EQ(f.frame, static_cast<int>(i));
    EXPECT_DOUBLE_EQ(f.expert[0].x, 0.0);
    EXPECT_DOUBLE_EQ(f.expert[0].y, 0.0);
    const auto g = goal_in_robot_frame(f.scene.robot.pose, f.scene.goal, route);
    for (int k = 0; k < 3; ++k) EXPECT_DOUBLE_EQ(f.goal[static_cast<std::size_t>(k)], g[static_cast<std::size_t>(k)]);
    for (const auto& e : expert)
      if (std::abs(e.scene.time - f.scene.time) < 1e-6)
        max_apart = std::max(max_apart, std::hypot(e.scene.robot.pose.x - f.scene.robot.pose.x,
                                                   e.scene.robot.pose.y - f.scene.robot.pose.y));
  }
  // The straight driver goes where the expert does not.
  EXPECT_GT(max_apart, 0.3);
  // Deterministic, and a full expert mix drives like the expert planner, not like the driver.
  const auto again = rollout_episode_driven(family, seed, 1000, 0.4, *straight, 0.0);
  ASSERT_EQ(again.size(), driven.size());
  for (std::size_t i = 0; i < driven.size(); ++i) EXPECT_DOUBLE_EQ(again[i].scene.robot.pose.x, driven[i].scene.robot.pose.x);
  auto expert_planner = make_planner("expert");
  const auto by_expert = rollout_episode_driven(family, seed, 1000, 0.4, *expert_planner, 0.0);
  const auto mixed = rollout_episode_driven(family, seed, 1000, 0.4, *straight, 1.0);
  ASSERT_EQ(mixed.size(), by_expert.size());
  for (std::size_t i = 0; i < mixed.size(); ++i) EXPECT_DOUBLE_EQ(mixed[i].scene.robot.pose.y, by_expert[i].scene.robot.pose.y);
}

TEST(Dataset, DriverSettingsAreChecked) {
  test::TempDir dir;
  auto c = small(dir.path(), 2);
  c.expert_mix = 0.5;
  EXPECT_THROW(c.validate(), SimError);  // a mix needs a driver
  c.driver = "straight";
  c.expert_mix = 1.5;
  EXPECT_THROW(c.validate(), SimError);
  c.expert_mix = 0.25;
  c.frames_per_episode = 3;
  const auto summary = generate_dataset(c);
  EXPECT_EQ(summary.samples, 4 * 3);
  c.out = dir / "other";
  c.driver = "no_such_planner";
  EXPECT_THROW(generate_dataset(c), SimError);
}

}  // namespace
}  // namespace olivia::sim
