// TSM (paper IV-C, Eq. 7) and the k* rule of D_TSM.
#include "olivia/model/tsm.hpp"

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>

#include "olivia/model/error.hpp"
#include "olivia/model/tpn.hpp"

namespace olivia::model {

void TsmConfig::validate() const {
  if (embed_dim <= 0 || hidden <= 0 || pose_hidden <= 0 || k < 1 || poses < 2)
    throw ModelError(ErrorKind::kInvalidArgument,
                     "TsmConfig: embed_dim, hidden, pose_hidden > 0, k >= 1, poses >= 2");
}
void to_json(nlohmann::json& j, const TsmConfig& c) {
  j = {{"embed_dim", c.embed_dim}, {"hidden", c.hidden}, {"pose_hidden", c.pose_hidden},
       {"k", c.k}, {"poses", c.poses}};
}
void from_json(const nlohmann::json& j, TsmConfig& c) {
  const TsmConfig d;
  c.embed_dim = j.value("embed_dim", d.embed_dim);
  c.hidden = j.value("hidden", d.hidden);
  c.pose_hidden = j.value("pose_hidden", d.pose_hidden);
  c.k = j.value("k", d.k);
  c.poses = j.value("poses", d.poses);
}

Tsm::Tsm(const TsmConfig& c)
    : text1(c.embed_dim, c.hidden), text2(c.hidden, c.hidden), pose(4, c.pose_hidden),
      score1(2 * c.hidden, c.hidden), score2(c.hidden, 1), gru(c.pose_hidden, c.hidden), cfg_(c) {
  c.validate();
}

// Rows are b*K + k throughout.
Mat Tsm::forward(const Mat& text_emb, const std::vector<Mat>& traj, Cache* cache) const {
  const int b = static_cast<int>(text_emb.rows()), k = static_cast<int>(traj.size());
  const int m = cfg_.hidden, steps = cfg_.poses - 1;
  if (k != cfg_.k || text_emb.cols() != cfg_.embed_dim)
    throw ModelError(ErrorKind::kInvalidArgument, "tsm: expects (B, embed_dim) text and K trajectories");
  for (const Mat& t : traj)
    if (t.rows() != b || t.cols() != 3 * cfg_.poses)
      throw ModelError(ErrorKind::kInvalidArgument, "tsm: a trajectory is not (B, 3P)");
  Mat t1 = text1.forward(text_emb, cache ? &cache->t1 : nullptr);
  const Mat e_tau = text2.forward(relu_forward(t1), cache ? &cache->t2 : nullptr);  // (B, M)
  // Pose features, stacked (steps * B*K, 4), row s*(B*K) + b*K + k.
  const int n = b * k;
  Mat feat(static_cast<Eigen::Index>(steps) * n, 4);
  for (int s = 0; s < steps; ++s)
    for (int i = 0; i < b; ++i)
      for (int j = 0; j < k; ++j) {
        const auto r = static_cast<Eigen::Index>(s) * n + i * k + j;
        const float* p = traj[j].row(i).data() + 3 * (s + 1);
        feat(r, 0) = p[0] / 4.0f;
        feat(r, 1) = p[1] / 4.0f;
        feat(r, 2) = std::cos(p[2]);
        feat(r, 3) = std::sin(p[2]);
      }
  Mat pz = pose.forward(feat, cache ? &cache->p : nullptr);
  const Mat ph = relu_forward(pz);
  std::vector<Mat> xs(steps);
  for (int s = 0; s < steps; ++s) xs[s] = ph.middleRows(static_cast<Eigen::Index>(s) * n, n);
  const std::vector<Mat> hs = gru.forward(xs, Mat::Zero(n, m), cache ? &cache->gru : nullptr);
  Mat cat(n, 2 * m);
  cat.leftCols(m) = hs.back();  // E_C,k
  for (int i = 0; i < b; ++i)
    cat.block(static_cast<Eigen::Index>(i) * k, m, k, m) = e_tau.row(i).replicate(k, 1);
  Mat s1 = score1.forward(cat, cache ? &cache->s1 : nullptr);
  const Mat sc = score2.forward(relu_forward(s1), cache ? &cache->s2 : nullptr);  // (B*K, 1)
  if (cache) {
    cache->t1_out = std::move(t1);
    cache->p_out = std::move(pz);
    cache->s1_out = std::move(s1);
    cache->e_tau = e_tau;
    cache->batch = b;
  }
  Mat scores(b, k);
  for (int i = 0; i < b; ++i)
    for (int j = 0; j < k; ++j) scores(i, j) = sc(i * k + j, 0);
  return scores;
}

void Tsm::backward(const Mat& dscores, const Cache& cache) {
  const int b = cache.batch, k = cfg_.k, m = cfg_.hidden, steps = cfg_.poses - 1, n = b * k;
  Mat dsc(n, 1);
  for (int i = 0; i < b; ++i)
    for (int j = 0; j < k; ++j) dsc(i * k + j, 0) = dscores(i, j);
  const Mat ds1 = relu_backward(score2.backward(dsc, cache.s2), cache.s1_out);
  const Mat dcat = score1.backward(ds1, cache.s1);
  Mat de_tau = Mat::Zero(b, m);
  for (int i = 0; i < b; ++i)
    de_tau.row(i) = dcat.block(static_cast<Eigen::Index>(i) * k, m, k, m).colwise().sum();
  std::vector<Mat> dys(steps);
  dys.back() = dcat.leftCols(m);
  std::vector<Mat> dxs;
  gru.backward(dys, cache.gru, &dxs);
  Mat dph(static_cast<Eigen::Index>(steps) * n, cfg_.pose_hidden);
  for (int s = 0; s < steps; ++s) dph.middleRows(static_cast<Eigen::Index>(s) * n, n) = dxs[s];
  pose.backward(relu_backward(dph, cache.p_out), cache.p, false);
  const Mat dt1 = relu_backward(text2.backward(de_tau, cache.t2), cache.t1_out);
  text1.backward(dt1, cache.t1, false);
}

void Tsm::parameters(ParamList& out) {
  text1.parameters("tsm.text1.", out);
  text2.parameters("tsm.text2.", out);
  pose.parameters("tsm.pose.", out);
  gru.parameters("tsm.gru.", out);
  score1.parameters("tsm.score1.", out);
  score2.parameters("tsm.score2.", out);
}

void Tsm::init(Rng& rng) {
  text1.init(rng);
  text2.init(rng);
  pose.init(rng);
  gru.init(rng);
  score1.init(rng);
  score2.init(rng);
}

// ---- k* -------------------------------------------------------------------------
int classify_trajectory(const float* traj, int poses, float dt, float v_max) {
  double len = 0;
  for (int t = 1; t < poses; ++t)
    len += std::hypot(traj[3 * t] - traj[3 * (t - 1)], traj[3 * t + 1] - traj[3 * (t - 1) + 1]);
  const double speed = len / (dt * (poses - 1));
  const double turn = traj[3 * (poses - 1) + 2];
  const double y = traj[3 * (poses - 1) + 1];
  if (speed < 0.15) return 4;                      // stop_and_yield
  if (turn > 0.6) return 5;                        // turn_left
  if (turn < -0.6) return 6;                       // turn_right
  if (y >= 0.3) return 1;                          // veer_left
  if (y <= -0.3) return 2;                         // veer_right
  if (speed < 0.75 * v_max) return 3;              // slow_down
  return 0;                                        // continue_straight
}

int select_k_star(const std::vector<const float*>& traj, const float* expert, int poses, float dt,
                  float v_max) {
  const int want = classify_trajectory(expert, poses, dt, v_max);
  int best = 0, best_match = -1;
  double bd = std::numeric_limits<double>::infinity(), bm = bd;
  for (std::size_t k = 0; k < traj.size(); ++k) {
    const double d = mean_xy_distance(traj[k], expert, poses);
    if (d < bd) {
      bd = d;
      best = static_cast<int>(k);
    }
    if (classify_trajectory(traj[k], poses, dt, v_max) == want && d < bm) {
      bm = d;
      best_match = static_cast<int>(k);
    }
  }
  return best_match >= 0 ? best_match : best;
}

}  // namespace olivia::model
