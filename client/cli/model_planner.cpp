// The "model" planner of the closed-loop harness (sim/harness.hpp): OLiVia-Nav's
// inference Pipeline on the robot's own sensors, rendered from the world's scene
// (first-person camera, 3-D LiDAR) with the goal in the robot frame. Options:
//   model=DIR            the model version directory (required)
//   controller=follower  (default) return tau* and let the harness follower track it,
//                        exactly as for the baselines; controller=nc uses the model's
//                        own PID (v, omega) instead.
//   shield=on            the safety shield (model/safety.hpp; off by default: the
//                        paper's rows are reported without it).
// Registered at start-up, so `olivia eval --planner model --model DIR` finds it.
#include <cmath>
#include <memory>

#include "model_planner.hpp"
#include "olivia/model/pipeline.hpp"
#include "olivia/sim/camera.hpp"
#include "olivia/sim/harness.hpp"
#include "olivia/sim/lidar.hpp"
#include "olivia/sim/route.hpp"

namespace olivia::cli {
namespace {

class ModelPlanner : public sim::Planner {
 public:
  ModelPlanner(std::shared_ptr<const model::Pipeline> p, bool use_nc, std::string name, bool shield)
      : p_(std::move(p)), nc_(use_nc), shield_(shield), name_(std::move(name)) {}
  std::string name() const override { return name_; }
  double rate_hz() const override { return 5.0; }
  sim::PlannerOutput plan(const sim::World& world) override {
    const sim::Scene& sc = world.scene();
    const sim::RgbImage img = sim::render_camera(sc);
    model::RgbImage rgb{img.width, img.height, img.rgb};
    const model::PointCloud cloud = sim::simulate_lidar(sc, {}, sim::lidar_seed(sc));
    // The goal pose as the data sets give it (sim/route.hpp): what the model was trained on.
    const auto g = sim::goal_in_robot_frame(sc.robot.pose, sc.goal, world.info().route);
    model::PlanRequest req;
    req.image = &rgb;
    req.lidar = &cloud;
    req.goal = {static_cast<float>(g[0]), static_cast<float>(g[1]), static_cast<float>(g[2])};
    req.goal_has_phi = true;
    req.v_now = sc.robot.v;
    req.omega_now = sc.robot.omega;
    req.shield = shield_;
    const model::PlanResult r = p_->plan(req);
    sim::PlannerOutput out;
    out.dt = p_->config().tpn.dt;
    const auto& poses = r.trajectories[static_cast<std::size_t>(r.selected)].poses;
    for (std::size_t i = 0; i < out.trajectory.size() && i < poses.size(); ++i)
      out.trajectory[i] = {poses[i][0], poses[i][1], poses[i][2]};
    if (nc_) {
      out.v = r.command.v;
      out.omega = r.command.omega;
    }
    return out;
  }

 private:
  std::shared_ptr<const model::Pipeline> p_;
  bool nc_;
  bool shield_;
  std::string name_;
};

}  // namespace

std::unique_ptr<sim::Planner> make_model_planner(std::shared_ptr<const model::Pipeline> p, bool use_nc,
                                                 const std::string& name, bool shield) {
  return std::make_unique<ModelPlanner>(std::move(p), use_nc, name, shield);
}

void register_model_planner() {
  sim::register_planner("model", [](const sim::PlannerOptions& o) -> std::unique_ptr<sim::Planner> {
    const auto it = o.find("model");
    if (it == o.end() || it->second.empty())
      throw sim::SimError(ErrorKind::kInvalidArgument, "planner 'model' needs --model DIR");
    const auto c = o.find("controller");
    const auto sh = o.find("shield");
    return make_model_planner(model::Pipeline::load(it->second), c != o.end() && c->second == "nc", "model",
                              sh != o.end() && sh->second == "on");
  });
}

namespace {
const bool registered = (register_model_planner(), true);
}  // namespace

}  // namespace olivia::cli
