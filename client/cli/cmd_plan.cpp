// olivia plan: one POST /v1/plan with an image, LiDAR and a goal; prints the five
// trajectories, the selected one and the velocity command.
#include <cstdio>
#include <iostream>
#include <memory>

#include "command.hpp"
#include "remote.hpp"

namespace olivia::cli {
namespace {

// Parses --goal; false when the text is not x,y[,phi].
bool parse_goal(const std::string& s, client::Goal& g) {
  char extra = 0;
  const int n = std::sscanf(s.c_str(), "%lf,%lf,%lf%c", &g.x, &g.y, &g.phi, &extra);
  g.has_phi = n == 3;
  return n == 2 || n == 3;
}

bool parse_velocity(const std::string& s, client::Velocity& v) {
  char extra = 0;
  return std::sscanf(s.c_str(), "%lf,%lf%c", &v.v, &v.omega, &extra) == 2;
}

struct PlanArgs {
  std::string image, lidar, goal, velocity, robot_id;
  bool no_store = false, no_shield = false, json = false;
};

int run(const PlanArgs& a) {
  return run_remote("plan", a.json, [&](Remote& r) -> int {
    client::PlanRequest req;
    parse_goal(a.goal, req.goal);
    if (!a.velocity.empty()) {
      client::Velocity v;
      parse_velocity(a.velocity, v);
      req.velocity = v;
    }
    if (a.no_shield) req.shield = false;
    if (!a.robot_id.empty()) req.robot_id = a.robot_id;
    req.store = !a.no_store;
    req.image = read_input(a.image);
    req.lidar = client::Lidar::from_file(a.lidar);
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

void setup(CLI::App& root) {
  auto a = std::make_shared<PlanArgs>();
  CLI::App* sub = root.add_subcommand("plan", "plan trajectories for one frame on a server (POST /v1/plan)");
  sub->footer(kRemoteFooter);
  sub->add_option("--image", a->image, "JPEG or PNG ('-' reads stdin)")->required()->check(file_or_stdin());
  sub->add_option("--lidar", a->lidar, ".pcd, .json ([[x,y,z],...]) or raw float32 xyz triples")
      ->required()
      ->check(existing_file());
  sub->add_option("--goal", a->goal, "goal in the robot frame (m, m, rad); phi: arrive with that heading")
      ->required()
      ->type_name("x,y[,phi]")
      ->check(CLI::Validator(
          [](std::string& s) {
            client::Goal g;
            return parse_goal(s, g) ? std::string{}
                                    : "expected x,y[,phi] (metres, metres, radians), got '" + s + "'";
          },
          "", "GOAL"));
  sub->add_option("--velocity", a->velocity, "the robot's odometry (m/s, rad/s; default at rest)")
      ->type_name("v,omega")
      ->check(CLI::Validator(
          [](std::string& s) {
            client::Velocity v;
            return parse_velocity(s, v) ? std::string{} : "expected v,omega (m/s, rad/s), got '" + s + "'";
          },
          "", "VELOCITY"));
  sub->add_option("--robot-id", a->robot_id, "the robot the frame comes from")->type_name("ID");
  sub->add_flag("--no-store", a->no_store, "do not keep the frame in the LLU buffer");
  sub->add_flag("--no-shield", a->no_shield, "plan without the safety shield");
  add_json_flag(sub, a->json);
  on_run(sub, [a] { return run(*a); });
}

}  // namespace

OLIVIA_CLI_COMMAND("plan", setup);

}  // namespace olivia::cli
