// The training steps of scripts/train-default through the real `olivia` binary: a
// DAgger data set (the committed model drives, the expert labels), a warm TPN round
// with the clearance loss and a TSM trained on retrieved captions; bad flags refused.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "olivia/model/pipeline.hpp"
#include "process.hpp"
#include "test_support.hpp"

namespace {

namespace fs = std::filesystem;
using olivia::test::run_capture;

std::string olivia_exe() { return (olivia::test::binary_dir() / "client" / "olivia").string(); }
std::string default_model() { return (olivia::test::source_dir() / "model" / "default").string(); }

nlohmann::json read_json(const fs::path& p) {
  std::ifstream in(p);
  return nlohmann::json::parse(in);
}

// The TPN's parameters of a model version, by name.
std::vector<std::pair<std::string, olivia::model::Mat>> tpn_params(const fs::path& dir) {
  olivia::model::Tpn tpn = olivia::model::Pipeline::load(dir)->tpn();
  olivia::model::ParamList ps;
  tpn.parameters(ps);
  std::vector<std::pair<std::string, olivia::model::Mat>> out;
  for (const auto& p : ps) out.emplace_back(p.name, p.param->value);
  return out;
}

class TrainCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new olivia::test::TempDir;
    const std::string d = dir_->path().string();
    // Expert data (train + val) and a DAgger set driven by the committed model.
    for (const std::string split : {"train", "val"}) {
      auto [rc, out] = run_capture(olivia_exe(), {"sim", "generate", "--out", d + "/expert/" + split, "--split", split,
                                                  "--scenario", "narrow_hallway", "--episodes", "1",
                                                  "--frames-per-episode", "3", "--image-size", "64x48", "--threads", "1"});
      ASSERT_EQ(rc, 0) << out;
    }
    auto [rc, out] = run_capture(olivia_exe(), {"sim", "generate", "--out", d + "/dagger", "--scenario",
                                                "static_groups_dynamic_people", "--episodes", "1",
                                                "--frames-per-episode", "3", "--image-size", "64x48", "--threads",
                                                "1", "--driver", "model", "--model", default_model(),
                                                "--expert-mix", "0.5", "--seed", "7"});
    ASSERT_EQ(rc, 0) << out;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static fs::path dir() { return dir_->path(); }
  static std::string data() {
    const std::string d = dir().string();
    return d + "/expert/train," + d + "/dagger," + d + "/expert/val";
  }
  static olivia::test::TempDir* dir_;
};
olivia::test::TempDir* TrainCli::dir_ = nullptr;

// scripts/train-default's replay rounds: the model drives among the real walkers of
// replay_train, the expert labels the states it reaches.
TEST_F(TrainCli, DaggerAmongRealWalkersIsLabelledByTheExpert) {
  const std::string out_dir = (dir() / "dagger_replay").string();
  auto [rc, out] = run_capture(olivia_exe(), {"sim", "generate", "--out", out_dir, "--scenario", "replay_train",
                                              "--episodes", "2", "--frames-per-episode", "2", "--image-size", "64x48",
                                              "--threads", "1", "--driver", "model", "--model", default_model(),
                                              "--expert-mix", "0.1", "--seed", "4000"});
  ASSERT_EQ(rc, 0) << out;
  std::ifstream in(fs::path(out_dir) / "manifest.jsonl");
  int n = 0;
  for (std::string line; std::getline(in, line); ++n) {
    const auto s = nlohmann::json::parse(line);
    EXPECT_EQ(s["scenario"], "replay_train");
    EXPECT_EQ(s["expert"].size(), 11u);
    EXPECT_TRUE(fs::exists(fs::path(out_dir) / s["lidar"].get<std::string>()));
  }
  EXPECT_GE(n, 2);
  EXPECT_LE(n, 4);
}

TEST_F(TrainCli, DaggerDataIsLabelledByTheExpertFromTheDriversStates) {
  std::ifstream in(dir() / "dagger" / "manifest.jsonl");
  std::vector<nlohmann::json> samples;
  for (std::string line; std::getline(in, line);) samples.push_back(nlohmann::json::parse(line));
  ASSERT_GE(samples.size(), 1u);
  ASSERT_LE(samples.size(), 3u);
  for (const auto& s : samples) {
    EXPECT_EQ(s["scenario"], "static_groups_dynamic_people");
    EXPECT_EQ(s["expert"].size(), 11u);
    EXPECT_DOUBLE_EQ(s["expert"][0][0].get<double>(), 0.0);
    EXPECT_TRUE(fs::exists(dir() / "dagger" / s["lidar"].get<std::string>()));
    EXPECT_GT(s["time"].get<double>(), 0.0);
  }
}

TEST_F(TrainCli, AWarmRoundKeepsTheTpnItStartsFromAndReportsClearance) {
  // With a zero learning rate a warm round must hand back exactly --init's TPN ...
  const fs::path warm = dir() / "warm";
  auto [rc, out] = run_capture(olivia_exe(), {"train", "--data", data(), "--out", warm.string(), "--stage", "tpn",
                                              "--init", default_model(), "--warm-tpn", "--lr-tpn", "0",
                                              "--clearance-weight", "0.3", "--epochs-tpn", "1", "--epochs-tsm", "1",
                                              "--threads", "1", "--max-tokens", "32", "--bank-size", "4"});
  ASSERT_EQ(rc, 0) << out;
  const auto init = tpn_params(default_model()), got = tpn_params(warm);
  ASSERT_EQ(init.size(), got.size());
  for (std::size_t i = 0; i < init.size(); ++i) {
    EXPECT_EQ(init[i].first, got[i].first);
    EXPECT_TRUE(init[i].second == got[i].second) << init[i].first;
  }
  const auto card = read_json(warm / "card.json");
  EXPECT_TRUE(card["metrics"]["tpn"].contains("val_clearance_violation_rate"));
  EXPECT_EQ(card["metrics"]["tsm"]["text"], "retrieved");
  // ... and a cold one (no --warm-tpn) a freshly initialised TPN.
  const fs::path cold = dir() / "cold";
  auto [rc2, out2] = run_capture(olivia_exe(), {"train", "--data", data(), "--out", cold.string(), "--stage", "tpn",
                                                "--init", default_model(), "--lr-tpn", "0", "--epochs-tpn", "1",
                                                "--epochs-tsm", "1", "--threads", "1", "--max-tokens", "32",
                                                "--bank-size", "4", "--tsm-text", "caption"});
  ASSERT_EQ(rc2, 0) << out2;
  const auto fresh = tpn_params(cold);
  bool differs = false;
  for (std::size_t i = 0; i < init.size(); ++i) differs = differs || !(init[i].second == fresh[i].second);
  EXPECT_TRUE(differs);
  EXPECT_EQ(read_json(cold / "card.json")["metrics"]["tsm"]["text"], "caption");
}

TEST_F(TrainCli, BadTrainingFlagsAreUsageErrors) {
  const std::string d = dir().string();
  auto [rc1, o1] = run_capture(olivia_exe(), {"train", "--data", data(), "--out", d + "/x", "--warm-tpn"});
  EXPECT_EQ(rc1, 2) << o1;  // --warm-tpn needs --init
  auto [rc2, o2] = run_capture(olivia_exe(), {"train", "--data", data(), "--out", d + "/y", "--tsm-text", "nope"});
  EXPECT_EQ(rc2, 2) << o2;
  auto [rc3, o3] = run_capture(olivia_exe(), {"sim", "generate", "--out", d + "/z", "--expert-mix", "0.5"});
  EXPECT_EQ(rc3, 2) << o3;  // a mix needs a driver
  auto [rc4, o4] = run_capture(olivia_exe(), {"sim", "generate", "--out", d + "/w", "--model", default_model()});
  EXPECT_EQ(rc4, 2) << o4;  // --model needs --driver
  auto [rc5, o5] = run_capture(olivia_exe(), {"sim", "generate", "--out", d + "/v", "--driver", "model"});
  EXPECT_EQ(rc5, 2) << o5;  // the model driver needs --model
  EXPECT_FALSE(fs::exists(dir() / "v" / "manifest.jsonl"));
}

}  // namespace
