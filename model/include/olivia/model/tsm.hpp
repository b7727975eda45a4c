// Trajectory Selection Module (paper IV-C, Eq. 7):
//   E_tau   = FFN_T(E_T)                        text FFN: Linear-ReLU-Linear, (B, D) -> (B, M)
//   E_C,k   = GRU(FFN_C(tau_k poses 1..10))     pose FFN Linear-ReLU, GRU(M), last hidden state
//   score_k = FFN_S(E_C,k (+) E_tau)            Linear(2M, M)-ReLU-Linear(M, 1)
//   L_TSM   = CE(softmax_k score_k, k*)
// Pose features: (x/4, y/4, cos phi, sin phi) per future pose.
// Names under "tsm.": text1, text2, pose, gru, score1, score2 (model/README.md).
//
// k* (the label, D_TSM): see select_k_star below.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "olivia/model/layers.hpp"
#include "olivia/model/tensor.hpp"

namespace olivia::model {

struct TsmConfig {
  int embed_dim = 128;  // D (E_T width)
  int hidden = 64;      // M
  int pose_hidden = 32; // pose FFN width (GRU input)
  int k = 5;
  int poses = 11;
  void validate() const;
};
void to_json(nlohmann::json& j, const TsmConfig& c);
void from_json(const nlohmann::json& j, TsmConfig& c);

class Tsm {
 public:
  Tsm() = default;
  explicit Tsm(const TsmConfig& c);
  struct Cache {
    Linear::Cache t1, t2, p, s1, s2;
    Mat t1_out, p_out, s1_out;  // pre-activations
    GRU::Cache gru;
    Mat e_tau;   // (B, M)
    int batch = 0;
  };
  // text_emb (B, D) (E_T), trajectories K matrices (B, 3P) -> scores (B, K).
  Mat forward(const Mat& text_emb, const std::vector<Mat>& trajectories, Cache* cache) const;
  // dscores (B, K): accumulates the tsm.* grads (inputs are data: no input grads).
  void backward(const Mat& dscores, const Cache& cache);
  void parameters(ParamList& out);  // "tsm.*"
  void init(Rng& rng);
  const TsmConfig& config() const { return cfg_; }

  Linear text1, text2, pose, score1, score2;
  GRU gru;
 private:
  TsmConfig cfg_;
};

// Geometric action classes of a trajectory (the same 8 names as the sim's
// actions: continue_straight, veer_left, veer_right, slow_down, stop_and_yield,
// turn_left, turn_right, follow). classify_trajectory follows the rule the
// expert labels actions with (sim/expert.hpp label_action) using only the
// trajectory itself: the route turn is taken as the heading change and the
// offset change as the lateral displacement relative to the reference
// trajectory `reference` (the expert's trajectory re-centred on its own heading
// change; pass nullptr to use the trajectory's own final y). "follow" is not
// distinguishable from geometry and is reported as slow_down.
//   mean speed < 0.15 m/s                 -> stop_and_yield
//   |heading change| > 0.6 rad            -> turn_left / turn_right
//   |final y| >= 0.3 m                    -> veer_left / veer_right
//   mean speed < 0.75 v_max               -> slow_down
//   otherwise                             -> continue_straight
int classify_trajectory(const float* traj, int poses, float dt, float v_max = 1.0f);

// k*: the index of the predicted trajectory that matches the caption's action.
// candidates = trajectories whose classify_trajectory equals the class of the
// expert's trajectory (the expert's action, by the same rule); among them the one
// with the smallest mean xy distance to the expert; when no candidate matches,
// the closest to the expert overall. trajectories: K rows of (3P) floats.
int select_k_star(const std::vector<const float*>& trajectories, const float* expert, int poses,
                  float dt, float v_max = 1.0f);

}  // namespace olivia::model
