// The inference pipeline: a model version written, loaded and planned with,
// including concurrent calls on one immutable Pipeline.
#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <thread>

#include "olivia/model/bpe_trainer.hpp"
#include "olivia/model/error.hpp"
#include "olivia/model/pipeline.hpp"

namespace om = olivia::model;
namespace fs = std::filesystem;

namespace {
fs::path write_random_version(const std::string& name, om::InputMask mask = {}, std::uint64_t clip_seed = 1) {
  const fs::path dir = fs::temp_directory_path() / ("olivia_pipeline_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  om::ClipConfig cc = om::ClipConfig::preset("lite");
  cc.vision_layers = cc.text_layers = 1;
  auto clip = om::ClipModel::random(cc, clip_seed);
  om::PipelineConfig pc;
  pc.tpn.embed_dim = pc.tsm.embed_dim = cc.embed_dim;
  pc.inputs = mask;
  om::Tpn tpn(pc.tpn);
  om::Tsm tsm(pc.tsm);
  om::Rng rng(2);
  tpn.init(rng);
  tsm.init(rng);
  const std::vector<std::string> caps = {"keep right and pass the man in the red shirt",
                                         "stop and yield to the woman with a walker",
                                         "continue straight down the empty hallway"};
  const auto merges = om::train_bpe(caps, {200, 1});
  nlohmann::json card = {{"seed", 1}};
  om::write_model_version(dir, {clip.get(), &tpn, &tsm, pc, merges, card, caps});
  return dir;
}

om::RgbImage test_image() {
  om::RgbImage img;
  img.width = 96;
  img.height = 72;
  img.pixels.resize(96 * 72 * 3);
  for (std::size_t i = 0; i < img.pixels.size(); ++i) img.pixels[i] = static_cast<std::uint8_t>((i * 37) % 251);
  return img;
}
}  // namespace

TEST(Pipeline, LoadPlanAndConcurrency) {
  const fs::path dir = write_random_version("a");
  for (const char* f : {"config.json", "model.safetensors", "merges.txt", "card.json", "bank.jsonl"})
    EXPECT_TRUE(fs::exists(dir / f)) << f;
  const auto p = om::Pipeline::load(dir);
  ASSERT_EQ(p->bank().size(), 3u);
  const om::RgbImage img = test_image();
  om::PointCloud cloud;
  for (int i = 0; i < 500; ++i) cloud.push_back({0.01f * i, 0.5f, 0.3f});
  om::PlanRequest req;
  req.image = &img;
  req.lidar = &cloud;
  req.goal = {5, 1, 0};
  const om::PlanResult r = p->plan(req);
  ASSERT_EQ(r.trajectories.size(), 5u);
  EXPECT_EQ(r.trajectories[0].poses.size(), 11u);
  EXPECT_GE(r.caption_index, 0);
  EXPECT_FALSE(r.caption.empty());
  EXPECT_NEAR(r.image_embedding.norm(), 1.0f, 1e-4);
  double psum = 0;
  for (const auto& t : r.trajectories) {
    EXPECT_LE(t.score, r.trajectories[r.selected].score);
    psum += t.probability;
  }
  EXPECT_NEAR(psum, 1.0, 1e-4);
  EXPECT_LE(std::abs(r.command.omega), p->config().controller.omega_max);
  EXPECT_GT(r.timings.total, 0);
  EXPECT_GE(r.timings.total, r.timings.tpn);
  // The retrieved caption equals the bank's top-1 for the same E_I.
  EXPECT_EQ(p->bank().top_k(p->embed_image(img), 1)[0].index, r.caption_index);
  // Concurrent calls give identical answers.
  std::vector<om::PlanResult> rs(4);
  std::vector<std::thread> ts;
  for (int i = 0; i < 4; ++i) ts.emplace_back([&, i] { rs[i] = p->plan(req); });
  for (auto& t : ts) t.join();
  for (const auto& x : rs) {
    EXPECT_EQ(x.selected, r.selected);
    EXPECT_TRUE(x.image_embedding.isApprox(r.image_embedding));
    for (int k = 0; k < 5; ++k)
      for (int j = 0; j < 11; ++j) EXPECT_EQ(x.trajectories[k].poses[j], r.trajectories[k].poses[j]);
  }
  // A caller's bank overrides the version's.
  const om::TextBank other = p->build_bank({"only one caption"});
  req.bank = &other;
  EXPECT_EQ(p->plan(req).caption, "only one caption");
  // Writing onto an existing version is refused.
  EXPECT_THROW(om::write_model_version(dir, {}), om::ModelError);
  fs::remove_all(dir);
}

TEST(Pipeline, ZeroedInputsAreRecordedAndUsed) {
  om::InputMask m;
  m.zero_lidar = true;
  const fs::path dir = write_random_version("b", m);
  const auto p = om::Pipeline::load(dir);
  EXPECT_TRUE(p->config().inputs.zero_lidar);
  const om::RgbImage img = test_image();
  om::PointCloud a, b;
  for (int i = 0; i < 300; ++i) b.push_back({1.0f + 0.01f * i, -0.5f, 0.4f});
  om::PlanRequest req;
  req.image = &img;
  req.lidar = &a;
  const auto r1 = p->plan(req);
  req.lidar = &b;
  const auto r2 = p->plan(req);
  EXPECT_EQ(r1.trajectories[0].poses, r2.trajectories[0].poses);  // LiDAR ignored
  fs::remove_all(dir);
}

TEST(Pipeline, MissingFilesNameTheFile) {
  const fs::path dir = fs::temp_directory_path() / "olivia_pipeline_test_missing";
  fs::create_directories(dir);
  try {
    om::Pipeline::load(dir);
    FAIL();
  } catch (const om::ModelError& e) {
    EXPECT_NE(std::string(e.what()).find("config.json"), std::string::npos);
  }
  fs::remove_all(dir);
}

// bank.safetensors: the version's bank embeddings, used only while they match the text
// encoder, merges and captions exactly; anything else is embedded again at load.
TEST(Pipeline, BankEmbeddingsCachedWithTheVersionAndCheckedAtLoad) {
  const fs::path dir = write_random_version("bank_cache");
  ASSERT_TRUE(fs::exists(dir / "bank.safetensors"));
  const auto cached = om::Pipeline::load(dir);
  EXPECT_TRUE(cached->bank_from_cache());
  om::TextBank fresh(cached->bank().dim());  // encoded now, not through the bank
  fresh.add_all(cached->bank().captions(), cached->clip().embed_texts(cached->tokenize(cached->bank().captions())));
  ASSERT_EQ(fresh.size(), cached->bank().size());
  EXPECT_LT((fresh.embeddings() - cached->bank().embeddings()).cwiseAbs().maxCoeff(), 1e-5);

  // another caption list: the cache does not match, the bank is embedded again
  {
    std::ofstream out(dir / "bank.jsonl", std::ios::app);
    out << R"({"caption": "slow down at the blind corner"})" << "\n";
  }
  const auto grown = om::Pipeline::load(dir);
  EXPECT_FALSE(grown->bank_from_cache());
  EXPECT_EQ(grown->bank().size(), 4u);
  EXPECT_LT((grown->bank().embeddings().topRows(3) - fresh.embeddings()).cwiseAbs().maxCoeff(), 1e-5);

  // another text encoder with the same captions: the other version's cache is refused
  const fs::path other = write_random_version("bank_cache_other", {}, 2);
  fs::copy_file(other / "bank.safetensors", dir / "bank.safetensors", fs::copy_options::overwrite_existing);
  fs::copy_file(other / "bank.jsonl", dir / "bank.jsonl", fs::copy_options::overwrite_existing);
  EXPECT_FALSE(om::Pipeline::load(dir)->bank_from_cache());
  EXPECT_TRUE(om::Pipeline::load(other)->bank_from_cache());
  fs::remove_all(other);

  // a damaged cache is only a cache
  { std::ofstream(dir / "bank.safetensors", std::ios::trunc) << "not safetensors"; }
  const auto damaged = om::Pipeline::load(dir);
  EXPECT_FALSE(damaged->bank_from_cache());
  EXPECT_EQ(damaged->bank().size(), 3u);
  fs::remove_all(dir);
}

// embed_texts: the version's own bank captions come from the bank (no encoding), the
// others are encoded, in chunks, exactly as the text encoder encodes them alone.
TEST(Pipeline, EmbedTextsReusesTheOwnBankAndEncodesTheRest) {
  const fs::path dir = write_random_version("embed_texts");
  const auto p = om::Pipeline::load(dir);
  ASSERT_EQ(p->bank().size(), 3u);
  std::vector<std::string> texts = {p->bank().caption(1), "a new caption about a crowded lobby"};
  for (int i = 0; i < 40; ++i) texts.push_back("caption number " + std::to_string(i));  // more than a chunk
  const om::Mat e = p->embed_texts(texts);
  ASSERT_EQ(e.rows(), static_cast<Eigen::Index>(texts.size()));
  EXPECT_EQ((e.row(0) - p->bank().embeddings().row(1)).cwiseAbs().maxCoeff(), 0.0f);
  for (std::size_t i = 1; i < texts.size(); ++i) {
    const om::Mat alone = p->clip().embed_texts(p->tokenize({texts[i]}));
    EXPECT_LT((e.row(static_cast<Eigen::Index>(i)) - alone.row(0)).cwiseAbs().maxCoeff(), 1e-5) << i;
  }
  EXPECT_EQ(p->embed_texts({}).rows(), 0);
  // token rows: at most text_context() ids, never empty
  EXPECT_EQ(static_cast<int>(p->tokenize({std::string(4000, 'a')})[0].size()), p->text_context());
  EXPECT_THROW(p->embed_token_rows({std::vector<std::int32_t>(static_cast<std::size_t>(p->text_context()) + 1, 1)}),
               om::ModelError);
  EXPECT_THROW(p->embed_token_rows({{}}), om::ModelError);
  const auto rows = p->tokenize({texts[1]});
  EXPECT_LT((p->embed_token_rows(rows).row(0) - e.row(1)).cwiseAbs().maxCoeff(), 1e-5);
  fs::remove_all(dir);
}

TEST(Pipeline, ConfigWithoutPlannerSectionsIsRefusedByName) {
  const fs::path dir = write_random_version("no_tpn");
  { std::ofstream(dir / "config.json", std::ios::trunc) << R"({"clip": {}})"; }
  try {
    om::Pipeline::load(dir);
    FAIL();
  } catch (const om::ModelError& e) {
    EXPECT_EQ(e.kind(), olivia::ErrorKind::kCorrupt);
    EXPECT_NE(std::string(e.what()).find("no tpn and tsm sections"), std::string::npos) << e.what();
  }
  fs::remove_all(dir);
}
