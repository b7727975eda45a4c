// SC-CLIP encoders (model/src/clip_encoders.cpp, clip_model.cpp).
#include "olivia/model/clip.hpp"

#include <thread>

#include <gtest/gtest.h>

#include "grad_check.hpp"
#include "olivia/model/error.hpp"
#include "test_support.hpp"
#include "tiny_clip.hpp"

namespace om = olivia::model;
using olivia::test::grad_matches;
using olivia::test::numeric_grad;
using olivia::test::random_mat;
using olivia::test::weighted_sum;
using om::Mat;

namespace {
om::ClipConfig tiny() { return olivia::test::tiny_clip_config(); }
// Random non-trivial values everywhere (LN weights/biases too).
void randomise(om::ClipModel& m, uint64_t seed) {
  uint64_t k = seed;
  for (auto& np : m.parameters()) {
    const float sc = np.name.find("ln_") != std::string::npos && np.name.find("weight") != std::string::npos ? 0.2f : 0.3f;
    Mat r = random_mat(np.param->value.rows(), np.param->value.cols(), ++k, sc);
    if (np.name.find("ln_") != std::string::npos && np.name.find("weight") != std::string::npos) r.array() += 1.0f;
    np.param->value = r;
  }
  m.logit_scale.value(0, 0) = 1.0f;
}
std::vector<float> random_images(int b, int res, uint64_t seed) {
  Mat m = random_mat(1, b * 3 * res * res, seed);
  return std::vector<float>(m.data(), m.data() + m.size());
}
}  // namespace

TEST(ClipConfig, PresetsAndHeads) {
  EXPECT_EQ(om::heads_for_width(768), 12);
  EXPECT_EQ(om::heads_for_width(128), 2);
  auto lite = om::ClipConfig::preset("lite");
  EXPECT_EQ(lite.vision_heads, 2);
  EXPECT_EQ(lite.context_length, 248);
  EXPECT_THROW(om::ClipConfig::preset("huge"), om::ModelError);
  auto bad = tiny();
  bad.vision_heads = 3;
  EXPECT_THROW(bad.validate(), om::ModelError);
}

TEST(ImageEncoder, GradientsOfEveryTensor) {
  om::ClipModel m(tiny());
  randomise(m, 100);
  const auto imgs = random_images(2, 8, 1);
  om::ImageEncoder::Cache c;
  Mat y = m.visual.forward(imgs, 2, &c);
  ASSERT_EQ(y.rows(), 2);
  ASSERT_EQ(y.cols(), 8);
  EXPECT_LT((y - m.visual.encode(imgs, 2)).cwiseAbs().maxCoeff(), 1e-6);
  Mat R = random_mat(2, 8, 2);
  m.visual.backward(R, c);
  auto f = [&] { return weighted_sum(m.visual.encode(imgs, 2), R); };
  om::ParamList ps;
  m.visual.parameters(ps);
  EXPECT_EQ(ps.front().name, "visual.conv1.weight");
  for (auto& np : ps) EXPECT_TRUE(grad_matches(np.param->grad, numeric_grad(np.param->value, f, 5e-3f), 2e-2)) << np.name;
}

TEST(TextEncoder, GradientsOfEveryTensorAndLongClipPositions) {
  om::ClipModel m(tiny());
  randomise(m, 200);
  // rows of different length; EOT (largest id 19) at the end; length 7 > pos_keep 4
  std::vector<std::vector<int32_t>> toks = {{18, 3, 5, 7, 2, 9, 19}, {18, 4, 19}};
  om::TextEncoder::Cache c;
  Mat y = m.text.forward(toks, &c);
  EXPECT_EQ(c.eot, (std::vector<int>{6, 2}));
  Mat R = random_mat(2, 8, 3);
  m.text.backward(R, c);
  auto f = [&] { return weighted_sum(m.text.encode(toks), R); };
  om::ParamList ps;
  m.text.parameters(ps);
  for (auto& np : ps) EXPECT_TRUE(grad_matches(np.param->grad, numeric_grad(np.param->value, f, 5e-3f), 2e-2)) << np.name;
  // rows < pos_keep use positional_embedding only, rows >= pos_keep use _res only
  EXPECT_EQ(m.text.positional_embedding.grad.middleRows(4, 8).cwiseAbs().maxCoeff(), 0.0f);
  EXPECT_EQ(m.text.positional_embedding_res.grad.topRows(4).cwiseAbs().maxCoeff(), 0.0f);
  EXPECT_GT(m.text.positional_embedding_res.grad.row(6).cwiseAbs().maxCoeff(), 0.0f);
}

TEST(TextEncoder, PaddingAfterEotDoesNotChangeTheEmbedding) {
  om::ClipModel m(tiny());
  randomise(m, 300);
  Mat a = m.text.encode({{18, 3, 19}});
  Mat b = m.text.encode({{18, 3, 19, 0, 0, 0, 0, 0}});  // CLIP pads with 0 to the context
  Mat both = m.text.encode({{18, 3, 19}, {18, 1, 2, 3, 4, 5, 6, 19}});
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-5);
  EXPECT_LT((a.row(0) - both.row(0)).cwiseAbs().maxCoeff(), 1e-5);
  EXPECT_THROW(m.text.encode({std::vector<int32_t>(13, 1)}), om::ModelError);  // > context
  EXPECT_THROW(m.text.encode({{18, 25}}), om::ModelError);                    // id >= vocab
}

TEST(LongClip, StretchKeeps20AndInterpolatesX4) {
  Mat pos = random_mat(77, 3, 4);
  Mat s = om::stretch_positional_embedding(pos, 20);
  ASSERT_EQ(s.rows(), 248);
  EXPECT_EQ(s.row(19), pos.row(19));
  EXPECT_EQ(s.row(20), pos.row(20));
  EXPECT_LT((s.row(22) - (pos.row(20) + pos.row(21)) / 2).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LT((s.row(23) - (pos.row(20) + 3 * pos.row(21)) / 4).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_EQ(s.row(244), pos.row(76));
  EXPECT_LT((s.row(247) - (pos.row(76) + 0.75f * (pos.row(76) - pos.row(75)))).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(ClipModel, SaveLoadRoundTripPlainClipAt77AndStretchOnRequest) {
  olivia::test::TempDir dir;
  auto c = tiny();
  auto m = om::ClipModel::random(c, 5);
  m->save(dir.path());
  auto l = om::ClipModel::load(dir.path());
  EXPECT_EQ(l->config().vision_layers, 2);
  EXPECT_EQ(l->config().vision_heads, 2);  // from config.json (16 / 64 would give 1)
  const auto imgs = random_images(1, 8, 6);
  EXPECT_LT((l->embed_images(imgs, 1) - m->embed_images(imgs, 1)).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_NEAR(m->embed_images(imgs, 1).row(0).norm(), 1.0, 1e-5);

  // a plain CLIP checkpoint: 77 positions, no _res, no config.json -> runs as CLIP at 77
  olivia::test::TempDir d2;
  auto c77 = om::ClipConfig::preset("lite");
  c77.vision_layers = c77.text_layers = 1;
  c77.context_length = 77;
  auto m77 = om::ClipModel::random(c77, 7);
  om::ParamList ps;
  for (auto& np : m77->parameters())
    if (np.name != "positional_embedding_res") ps.push_back(np);
  om::write_safetensors(d2 / "model.safetensors", ps);
  auto l77 = om::ClipModel::load(d2.path());
  EXPECT_EQ(l77->config().context_length, 77);
  EXPECT_EQ(l77->positions_note(), "77 positions as stored");
  std::vector<int32_t> long_caption(40);  // past the 20 positions Long-CLIP keeps
  for (int i = 0; i < 40; ++i) long_caption[i] = 1 + (i * 37) % 4000;
  long_caption.back() = 4095;
  const std::vector<std::vector<int32_t>> t = {{1, 2, 3, 4095}}, tl = {long_caption};
  EXPECT_LT((l77->embed_texts(tl) - m77->embed_texts(tl)).cwiseAbs().maxCoeff(), 1e-6);

  // the Long-CLIP stretch only when asked: 248 positions, equal on the first 20 only
  auto s248 = om::ClipModel::load(d2.path(), 248);
  EXPECT_EQ(s248->config().context_length, 248);
  EXPECT_EQ(s248->text.positional_embedding.value.rows(), 248);
  EXPECT_EQ(s248->text.positional_embedding_res.value, s248->text.positional_embedding.value);
  EXPECT_NE(s248->positions_note().find("stretched to 248"), std::string::npos) << s248->positions_note();
  EXPECT_LT((s248->embed_texts(t) - m77->embed_texts(t)).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_GT((s248->embed_texts(tl) - m77->embed_texts(tl)).cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_THROW(om::ClipModel::load(d2.path(), 250), om::ModelError);  // 4*77 - 3*20 = 248 only
}

TEST(ClipModel, MissingOrMisShapedTensorIsNamed) {
  olivia::test::TempDir dir;
  auto m = om::ClipModel::random(tiny(), 8);
  om::ParamList ps;
  for (auto& np : m->parameters())
    if (np.name != "visual.ln_post.bias") ps.push_back(np);
  om::write_safetensors(dir / "model.safetensors", ps);
  try {
    om::ClipModel::load(dir.path());
    FAIL() << "no error";
  } catch (const om::ModelError& e) {
    EXPECT_NE(std::string(e.what()).find("visual.ln_post.bias"), std::string::npos) << e.what();
  }
}

TEST(ClipModel, ConcurrentInferenceMatchesSerial) {
  auto m = om::ClipModel::random(tiny(), 9);
  const auto imgs = random_images(3, 8, 10);
  std::vector<std::vector<int32_t>> toks = {{18, 1, 19}, {18, 2, 3, 19}};
  const Mat ei = m->embed_images(imgs, 3), et = m->embed_texts(toks);
  std::vector<std::thread> th;
  std::vector<int> ok(8, 0);
  for (int i = 0; i < 8; ++i)
    th.emplace_back([&, i] {
      bool good = true;
      for (int k = 0; k < 20; ++k)
        good = good && (m->embed_images(imgs, 3) - ei).cwiseAbs().maxCoeff() == 0.0f &&
               (m->embed_texts(toks) - et).cwiseAbs().maxCoeff() == 0.0f;
      ok[i] = good;
    });
  for (auto& t : th) t.join();
  for (int i = 0; i < 8; ++i) EXPECT_TRUE(ok[i]) << i;
}
