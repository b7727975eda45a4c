// The "server" planner of the closed-loop harness: the world's robot driven through a
// real oliviad, as a robot would drive it. At 5 Hz it renders its camera frame (PNG)
// and LiDAR scan, sends them with the goal pose (as the data sets give it) and its odometry to
// POST /v1/plan over one keep-alive connection, and uses the answer:
//   controller=follower  (default) the selected trajectory, tracked by the harness
//                        follower (as the in-process "model" planner does);
//   controller=nc        the daemon's (v, omega) command, applied as given.
// Options: server=URL (required), token=T (else $OLIVIA_TOKEN), shield=on|off (the
// daemon's per-request switch; default off, as the paper's rows are reported).
// Registered at start-up, so `olivia eval --server URL` finds it.
#include <cmath>
#include <cstdlib>
#include <memory>

#include "olivia/client/api.hpp"
#include "olivia/sim/camera.hpp"
#include "olivia/sim/harness.hpp"
#include "olivia/sim/lidar.hpp"
#include "olivia/sim/route.hpp"

namespace olivia::cli {
namespace {

class ServerPlanner : public sim::Planner {
 public:
  ServerPlanner(client::ClientConfig c, bool use_nc, bool shield)
      : api_(std::move(c)), nc_(use_nc), shield_(shield) {}
  std::string name() const override { return "server"; }
  double rate_hz() const override { return 5.0; }
  sim::PlannerOutput plan(const sim::World& world) override {
    const sim::Scene& sc = world.scene();
    client::PlanRequest req;
    req.image = sim::encode_png(sim::render_camera(sc));
    const auto cloud = sim::simulate_lidar(sc, {}, sim::lidar_seed(sc));
    req.lidar.points.assign(cloud.begin(), cloud.end());
    const auto g = sim::goal_in_robot_frame(sc.robot.pose, sc.goal, world.info().route);
    req.goal = {g[0], g[1], g[2], true};
    req.velocity = client::Velocity{sc.robot.v, sc.robot.omega};
    req.shield = shield_;
    req.robot_id = "olivia-eval";
    req.store = false;
    const client::PlanResult r = api_.plan(req);
    if (r.selected < 0 || static_cast<std::size_t>(r.selected) >= r.trajectories.size()) {
      throw sim::SimError(ErrorKind::kInternal, "server planner: the answer has no selected trajectory");
    }
    sim::PlannerOutput out;
    const auto& t = r.trajectories[static_cast<std::size_t>(r.selected)];
    if (t.times.size() >= 2) out.dt = t.times[1] - t.times[0];
    for (std::size_t i = 0; i < out.trajectory.size() && i < t.poses.size(); ++i)
      out.trajectory[i] = {t.poses[i][0], t.poses[i][1], t.poses[i][2]};
    if (nc_) {
      out.v = r.v;
      out.omega = r.omega;
    }
    return out;
  }

 private:
  client::Api api_;
  bool nc_, shield_;
};

void register_server_planner() {
  sim::register_planner("server", [](const sim::PlannerOptions& o) -> std::unique_ptr<sim::Planner> {
    const auto it = o.find("server");
    if (it == o.end() || it->second.empty())
      throw sim::SimError(ErrorKind::kInvalidArgument, "planner 'server' needs --server URL");
    client::ClientConfig c;
    c.server = it->second;
    if (const auto t = o.find("token"); t != o.end()) c.token = t->second;
    else if (const char* env = std::getenv("OLIVIA_TOKEN")) c.token = env;
    const auto ctl = o.find("controller");
    const auto sh = o.find("shield");
    return std::make_unique<ServerPlanner>(c, ctl != o.end() && ctl->second == "nc", sh != o.end() && sh->second == "on");
  });
}

const bool registered = (register_server_planner(), true);

}  // namespace
}  // namespace olivia::cli
