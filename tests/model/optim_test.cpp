// AdamW, cosine schedule, clipping, early stopping, registry, init (model/src/optim.cpp).
#include "olivia/model/optim.hpp"

#include <cmath>
#include <filesystem>
#include <unistd.h>

#include <gtest/gtest.h>

namespace om = olivia::model;
using om::Mat;

TEST(AdamW, FirstStepsMatchTorchFormula) {
  om::Param p({2});
  p.value << 1.0f, -2.0f;
  om::ParamList ps = {{"p", &p}};
  om::AdamWConfig cfg;
  cfg.lr = 0.1f;
  cfg.weight_decay = 0.5f;
  om::AdamW opt(cfg);
  // reference, in double, of torch.optim.AdamW for two steps with grads g1, g2
  double v[2] = {1.0, -2.0}, m[2] = {0, 0}, s[2] = {0, 0};
  const double g[2][2] = {{0.3, -0.1}, {-0.2, 0.4}};
  for (int t = 1; t <= 2; ++t) {
    p.grad << static_cast<float>(g[t - 1][0]), static_cast<float>(g[t - 1][1]);
    opt.step(ps);
    for (int i = 0; i < 2; ++i) {
      v[i] *= 1.0 - 0.1 * 0.5;
      m[i] = 0.9 * m[i] + 0.1 * g[t - 1][i];
      s[i] = 0.999 * s[i] + 0.001 * g[t - 1][i] * g[t - 1][i];
      const double mh = m[i] / (1 - std::pow(0.9, t)), sh = s[i] / (1 - std::pow(0.999, t));
      v[i] -= 0.1 * mh / (std::sqrt(sh) + 1e-8);
      EXPECT_NEAR(p.value(0, i), v[i], 1e-5) << "step " << t << " i " << i;
    }
  }
  EXPECT_EQ(opt.steps(), 2);
}

TEST(AdamW, SkipsFrozenAndMinimisesQuadratic) {
  om::Param a({3}), frozen({1});
  a.value << 3, -1, 2;
  frozen.value << 5;
  frozen.requires_grad = false;
  om::ParamList ps = {{"a", &a}, {"f", &frozen}};
  om::AdamWConfig cfg;
  cfg.lr = 0.05f;
  cfg.weight_decay = 0.0f;
  om::AdamW opt(cfg);
  for (int i = 0; i < 500; ++i) {
    om::zero_grads(ps);
    a.grad = 2 * a.value;  // d/da |a|^2
    frozen.grad.setOnes();
    opt.step(ps);
  }
  EXPECT_LT(a.value.norm(), 0.05);
  EXPECT_EQ(frozen.value(0, 0), 5.0f);
}

TEST(AdamW, SavedMomentsResumeExactlyWhereTheRunStopped) {
  auto make = [] {
    om::Param p({2, 3});
    for (int i = 0; i < 6; ++i) p.value.data()[i] = 0.1f * static_cast<float>(i) - 0.2f;
    return p;
  };
  auto grad = [](om::Param& p, int step) {
    for (int i = 0; i < 6; ++i) p.grad.data()[i] = std::sin(0.7f * static_cast<float>(i + step)) + p.value.data()[i];
  };
  om::Param a = make(), b = make();
  om::ParamList pa{{"w", &a}}, pb{{"w", &b}};
  om::AdamW oa({0.05f, 0.9f, 0.999f, 1e-8f, 0.01f}), ob({0.05f, 0.9f, 0.999f, 1e-8f, 0.01f});
  for (int s = 0; s < 3; ++s) {
    grad(a, s);
    oa.step(pa);
  }
  const auto path = std::filesystem::temp_directory_path() / ("olivia_adamw_" + std::to_string(::getpid()) + ".safetensors");
  oa.save_state(path, pa);
  b.value = a.value;  // the weights come from the model checkpoint
  ob.restore_state(path, pb);
  std::filesystem::remove(path);
  EXPECT_EQ(ob.steps(), 3);
  for (int s = 3; s < 6; ++s) {
    grad(a, s);
    grad(b, s);
    oa.step(pa);
    ob.step(pb);
  }
  EXPECT_EQ((a.value - b.value).cwiseAbs().maxCoeff(), 0.0f);
  // Restarted moments (the old behaviour) would not match.
  om::Param c = make();
  om::ParamList pc{{"w", &c}};
  om::AdamW oc({0.05f, 0.9f, 0.999f, 1e-8f, 0.01f});
  for (int s = 0; s < 3; ++s) {
    grad(c, s);
    oc.step(pc);
  }
  om::AdamW fresh({0.05f, 0.9f, 0.999f, 1e-8f, 0.01f});
  for (int s = 3; s < 6; ++s) {
    grad(c, s);
    fresh.step(pc);
  }
  EXPECT_GT((a.value - c.value).cwiseAbs().maxCoeff(), 1e-4f);
}

TEST(CosineSchedule, WarmupThenCosine) {
  om::CosineSchedule s{1.0f, 0.1f, 10, 110};
  EXPECT_NEAR(s.lr(0), 0.1, 1e-6);
  EXPECT_NEAR(s.lr(9), 1.0, 1e-6);
  EXPECT_NEAR(s.lr(10), 1.0, 1e-6);
  EXPECT_NEAR(s.lr(60), 0.55, 1e-5);  // half way
  EXPECT_NEAR(s.lr(110), 0.1, 1e-6);
  EXPECT_NEAR(s.lr(500), 0.1, 1e-6);
  EXPECT_GT(s.lr(30), s.lr(40));
}

TEST(ClipGradNorm, ScalesToMaxNorm) {
  om::Param a({2}), b({1});
  a.grad << 3, 0;
  b.grad << 4;
  om::ParamList ps = {{"a", &a}, {"b", &b}};
  EXPECT_NEAR(om::clip_grad_norm(ps, 1.0), 5.0, 1e-9);
  EXPECT_NEAR(std::sqrt(a.grad.squaredNorm() + b.grad.squaredNorm()), 1.0, 1e-5);
  EXPECT_NEAR(a.grad(0, 0) / b.grad(0, 0), 0.75, 1e-6);
  EXPECT_NEAR(om::clip_grad_norm(ps, 10.0), 1.0, 1e-5);  // below max: untouched
  EXPECT_NEAR(b.grad(0, 0), 0.8, 1e-5);
}

TEST(EarlyStopping, StopsAfterPatienceAndTracksBest) {
  om::EarlyStopping es(2);
  EXPECT_FALSE(es.update(1.0));
  EXPECT_TRUE(es.improved());
  EXPECT_FALSE(es.update(0.5));
  EXPECT_FALSE(es.update(0.6));
  EXPECT_FALSE(es.improved());
  EXPECT_TRUE(es.update(0.7));
  EXPECT_EQ(es.best_epoch(), 1);
  EXPECT_DOUBLE_EQ(es.best(), 0.5);
}

TEST(Init, SeededAndShaped) {
  om::Param a({4, 3, 2, 2}), b({4, 3, 2, 2});
  EXPECT_EQ(a.value.rows(), 4);
  EXPECT_EQ(a.value.cols(), 12);
  om::Rng r1(7), r2(7), r3(8);
  om::init_normal(a, 0.02f, r1);
  om::init_normal(b, 0.02f, r2);
  EXPECT_EQ(a.value, b.value);
  om::init_normal(b, 0.02f, r3);
  EXPECT_NE(a.value, b.value);
  om::ParamList ps = {{"a", &a}};
  EXPECT_EQ(om::find_param(ps, "a"), &a);
  EXPECT_EQ(om::find_param(ps, "zz"), nullptr);
  EXPECT_EQ(om::shape_string(a.shape), "[4, 3, 2, 2]");
}
