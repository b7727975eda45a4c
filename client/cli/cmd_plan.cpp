// olivia plan: one POST /v1/plan with an image, LiDAR and a goal; prints the five
// trajectories, the selected one and the velocity command.
#include <cstdio>
#include <iostream>

#include "command.hpp"
#include "remote.hpp"

namespace olivia::cli {
namespace {

client::Goal parse_goal(const std::string& s) {
  client::Goal g;
  char extra = 0;
  const int n = std::sscanf(s.c_str(), "%lf,%lf,%lf%c", &g.x, &g.y, &g.phi, &extra);
  if (n != 2 && n != 3) usage_error("--goal: expected x,y[,phi] (metres, metres, radians), got '" + s + "'");
  g.has_phi = n == 3;
  return g;
}

client::Velocity parse_velocity(const std::string& s) {
  client::Velocity v;
  char extra = 0;
  if (std::sscanf(s.c_str(), "%lf,%lf%c", &v.v, &v.omega, &extra) != 2) {
    usage_error("--velocity: expected v,omega (m/s, rad/s), got '" + s + "'");
  }
  return v;
}

int run(const std::vector<std::string>& args) {
  return run_remote("plan", args, [](Args& a, Remote& r) {
    auto image = a.value("--image");
    auto lidar = a.value("--lidar");
    auto goal = a.value("--goal");
    if (!image || !lidar || !goal) usage_error("plan needs --image F --lidar F --goal x,y[,phi]");
    client::PlanRequest req;
    req.goal = parse_goal(*goal);
    if (auto v = a.value("--velocity")) req.velocity = parse_velocity(*v);
    if (a.flag("--no-shield")) req.shield = false;
    if (auto id = a.value("--robot-id")) req.robot_id = *id;
    req.store = !a.flag("--no-store");
    a.positional();
    req.image = read_input(*image);
    req.lidar = client::Lidar::from_file(*lidar);
    client::Api api(r.config);
    auto plan = api.plan(req);
    if (r.json) {
      print_json(plan.raw);
      return kExitOk;
    }
    std::vector<std::vector<std::string>> rows;
    for (std::size_t k = 0; k < plan.trajectories.size(); ++k) {
      const auto& t = plan.trajectories[k];
      std::string end = "-";
      if (!t.poses.empty()) {
        const auto& p = t.poses.back();
        end = fixed(p[0], 2) + ", " + fixed(p[1], 2) + ", " + fixed(p[2], 2);
      }
      rows.push_back({static_cast<int>(k) == plan.selected ? "*" : "", std::to_string(k), fixed(t.score, 3),
                      std::to_string(t.poses.size()), end});
    }
    print_table({"SEL", "K", "SCORE", "POSES", "END (x, y, phi)"}, rows);
    std::cout << "selected: " << plan.selected << "   control: v=" << fixed(plan.v, 3)
              << " m/s  omega=" << fixed(plan.omega, 3) << " rad/s\n";
    std::cout << "goal: " << fixed(plan.goal.distance, 2) << " m at " << fixed(plan.goal.bearing, 2) << " rad, "
              << plan.goal.mode << (plan.goal.reached ? " (reached)" : "") << '\n';
    if (plan.shield.enabled && plan.shield.action != "none") {
      std::cout << "shield: " << plan.shield.action << " (the TSM chose " << plan.shield.original << ")\n";
    }
    std::cout << "model: " << plan.model_version;
    if (plan.image_id) std::cout << "   buffered as image " << *plan.image_id;
    std::cout << '\n';
    if (!plan.context.caption.empty()) {
      std::cout << "context (similarity " << fixed(plan.context.similarity, 3) << "): "
                << shorten(plan.context.caption, 160) << '\n';
    }
    if (plan.timing_ms.count("total")) std::cout << "total " << fixed(plan.timing_ms["total"], 1) << " ms\n";
    return kExitOk;
  });
}

}  // namespace

OLIVIA_CLI_COMMAND("plan", "plan trajectories for one frame on a server (POST /v1/plan)",
                   std::string("usage: olivia plan --image F --lidar F --goal x,y[,phi] [--velocity v,omega]\n"
                               "                   [--robot-id ID] [--no-store] [--no-shield]\n"
                               "  --image F        JPEG or PNG ('-' reads stdin)\n"
                               "  --lidar F        .pcd, .json ([[x,y,z],...]) or raw float32 xyz triples\n"
                               "  --goal x,y[,phi] goal in the robot frame (m, m, rad); phi: arrive with that heading\n"
                               "  --velocity v,omega  the robot's odometry (m/s, rad/s; default at rest)\n"
                               "  --no-store       do not keep the frame in the LLU buffer\n"
                               "  --no-shield      plan without the safety shield\n") +
                       kRemoteFlagsHelp,
                   run);

}  // namespace olivia::cli
