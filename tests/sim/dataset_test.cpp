// Tests for sim/src/dataset.cpp: a small data set is written, read back, has the
// manifest keys of ARCHITECTURE.md, and is identical for any thread count.
#include "olivia/sim/dataset.hpp"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "olivia/model/lidar_io.hpp"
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

}  // namespace
}  // namespace olivia::sim
