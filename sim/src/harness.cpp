#include "olivia/sim/harness.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>

#include "olivia/sim/baselines.hpp"
#include "olivia/sim/route.hpp"
#include "olivia/sim/scenarios.hpp"

namespace olivia::sim {

namespace {

std::mutex& registry_mutex() {
  static std::mutex m;
  return m;
}
std::map<std::string, PlannerFactory>& registry() {
  static std::map<std::string, PlannerFactory> r;
  return r;
}

// The plan's reference at time t after it was made: pose, speed, turn rate.
struct Reference {
  Pose2 pose;
  double v = 0, omega = 0;
};

Reference reference_at(const Trajectory& plan, double dt, double t) {
  const int last = static_cast<int>(plan.size()) - 1;
  Reference r;
  if (t >= dt * last) {
    r.pose = plan[last];
    return r;
  }
  t = std::max(0.0, t);
  const int i = std::min(last - 1, static_cast<int>(t / dt));
  const double f = (t - i * dt) / dt;
  const Pose2& a = plan[i];
  const Pose2& b = plan[i + 1];
  const double dphi = wrap_angle(b.phi - a.phi);
  r.pose = {a.x + f * (b.x - a.x), a.y + f * (b.y - a.y), wrap_angle(a.phi + f * dphi)};
  r.v = std::hypot(b.x - a.x, b.y - a.y) / dt;
  r.omega = dphi / dt;
  return r;
}

}  // namespace

void register_planner(const std::string& name, PlannerFactory factory) {
  std::lock_guard<std::mutex> lock(registry_mutex());
  registry()[name] = std::move(factory);
}

std::unique_ptr<Planner> make_planner(const std::string& name, const PlannerOptions& options) {
  register_builtin_planners();
  PlannerFactory f;
  {
    std::lock_guard<std::mutex> lock(registry_mutex());
    const auto it = registry().find(name);
    if (it != registry().end()) f = it->second;
  }
  if (!f) {
    std::string known;
    for (const auto& n : planner_names()) known += (known.empty() ? "" : ", ") + n;
    throw SimError(ErrorKind::kInvalidArgument,
                   "unknown planner '" + name + "' (known: " + known + ")");
  }
  return f(options);
}

std::vector<std::string> planner_names() {
  register_builtin_planners();
  std::lock_guard<std::mutex> lock(registry_mutex());
  std::vector<std::string> out;
  for (const auto& [k, v] : registry()) out.push_back(k);
  return out;
}

Command limit_command(const Command& desired, const Robot& robot, double dt,
                      const FollowerConfig& cfg) {
  Command c;
  c.v = std::clamp(desired.v, cfg.v_min, cfg.v_max);
  c.omega = std::clamp(desired.omega, -cfg.omega_max, cfg.omega_max);
  c.v = std::clamp(c.v, robot.v - cfg.a_max * dt, robot.v + cfg.a_max * dt);
  c.omega = std::clamp(c.omega, robot.omega - cfg.alpha_max * dt, robot.omega + cfg.alpha_max * dt);
  return c;
}

Robot integrate_unicycle(const Robot& robot, const Command& cmd, double dt) {
  Robot r = robot;
  const double mid = r.pose.phi + 0.5 * cmd.omega * dt;
  r.pose.x += cmd.v * dt * std::cos(mid);
  r.pose.y += cmd.v * dt * std::sin(mid);
  r.pose.phi = wrap_angle(r.pose.phi + cmd.omega * dt);
  r.v = cmd.v;
  r.omega = cmd.omega;
  return r;
}

// Kanayama-style tracking of the time-parametrised plan: the reference one step
// ahead, errors in the robot frame, v = v_r cos e_th + k_x e_x,
// omega = omega_r + v_r (k_y e_y + k_th sin e_th).
Command follow_trajectory(const Trajectory& plan, double plan_dt, const Pose2& plan_origin,
                          double age, const Robot& robot, double dt, const FollowerConfig& cfg) {
  const Reference ref = reference_at(plan, plan_dt, age + dt);
  // Reference pose in the world frame.
  const Vec2 rw = robot_to_world(plan_origin, Vec2(ref.pose.x, ref.pose.y));
  const double rphi = wrap_angle(plan_origin.phi + ref.pose.phi);
  const Vec2 e = world_to_robot(robot.pose, rw);
  const double e_th = wrap_angle(rphi - robot.pose.phi);
  const double k_x = 1.5, k_y = 3.0, k_th = cfg.k_heading;
  Command c;
  c.v = ref.v * std::cos(e_th) + k_x * e.x();
  c.omega = ref.omega + std::max(ref.v, 0.2) * (k_y * e.y() + k_th * std::sin(e_th));
  if (ref.v < 0.02 && std::abs(e.x()) < 0.05) c.v = 0;  // the plan says stand still
  return limit_command(c, robot, dt, cfg);
}

EpisodeMetrics run_episode(const std::string& family, unsigned long long seed, Planner& planner,
                           const HarnessConfig& config, const StepObserver& observer) {
  return run_episode(make_world(family, seed), planner, config, observer);
}

EpisodeMetrics run_episode(World world, Planner& planner, const HarnessConfig& config,
                           const StepObserver& observer) {
  EpisodeMetrics m;
  m.scenario = world.scene().scenario;
  m.seed = world.scene().seed;
  m.planner = planner.name();
  planner.reset();
  const double dt = world.dt();
  const double period = 1.0 / std::max(1e-3, planner.rate_hz());
  const double limit = world.info().time_limit;
  const double route_len = std::max(0.1, route_length(world.info().route));
  PsvAccumulator psv25{0.25}, psv50{0.5};
  std::vector<Vec2> path;
  path.emplace_back(world.scene().robot.pose.x, world.scene().robot.pose.y);
  TimedPath timed;  // the same with times, for the replay families' ADE/FDE
  timed.time.push_back(0.0);
  timed.pos.push_back(path.back());
  PlannerOutput plan;
  Pose2 plan_origin = world.scene().robot.pose;
  double plan_time = 0, next_plan = 0;
  double sum_mse = 0, sum_haus = 0;
  ExpertPlan expert_prev;
  bool have_prev = false;
  m.min_gap = std::numeric_limits<double>::infinity();
  m.min_obstacle_gap = std::numeric_limits<double>::infinity();
  double t = 0;
  while (t < limit - 1e-9) {
    if (t >= next_plan - 1e-9) {
      plan = planner.plan(world);
      plan_origin = world.scene().robot.pose;
      plan_time = t;
      next_plan += period;
      if (config.compare_with_expert) {
        const ExpertPlan e = expert_plan(world, config.expert, have_prev ? &expert_prev : nullptr);
        expert_prev = e;
        have_prev = true;
        sum_mse += trajectory_mse(plan.trajectory, e.trajectory);
        sum_haus += trajectory_hausdorff(plan.trajectory, e.trajectory);
        ++m.plans;
      }
    }
    const Robot& robot = world.scene().robot;
    Command cmd;
    if (plan.v && plan.omega && t - plan_time < 1e-9) {
      cmd = limit_command({*plan.v, *plan.omega}, robot, dt, config.follower);
    } else {
      cmd = follow_trajectory(plan.trajectory, plan.dt, plan_origin, t - plan_time, robot, dt,
                              config.follower);
    }
    world.set_robot(integrate_unicycle(robot, cmd, dt));
    world.step();
    t += dt;
    const Robot& now = world.scene().robot;
    path.emplace_back(now.pose.x, now.pose.y);
    timed.time.push_back(t);
    timed.pos.push_back(path.back());
    double gap = std::numeric_limits<double>::infinity();
    const auto& people = world.scene().people;
    for (std::size_t i = 0; i < people.size(); ++i) {
      if (world.present(i)) gap = std::min(gap, robot_person_gap(now, people[i]));
    }
    m.min_gap = std::min(m.min_gap, gap);
    const double wall_gap = robot_obstacle_gap(now, world.obstacles());
    m.min_obstacle_gap = std::min(m.min_obstacle_gap, wall_gap);
    psv25.add(gap, dt);
    psv50.add(gap, dt);
    if (observer) observer(world, plan);
    const bool hit_person = gap < 0;
    if (hit_person || robot_hits_obstacle(wall_gap)) {
      if (!m.collision) {
        m.collided_with = hit_person ? "person" : "obstacle";
        m.collision_time = t;
        m.collision_x = now.pose.x;
        m.collision_y = now.pose.y;
        const RouteProjection at = project_on_route(world.info().route, Vec2(now.pose.x, now.pose.y));
        m.collision_s = at.s;
        m.collision_d = at.d;
      }
      m.collision = true;
      if (config.stop_on_collision) break;
    }
    if ((Vec2(now.pose.x, now.pose.y) - world.scene().goal).norm() < world.info().goal_tolerance) {
      m.success = !m.collision;
      break;
    }
  }
  m.timeout = !m.success && !m.collision;
  m.time_to_goal = t;
  m.path_length_ratio = path_length(path) / route_len;
  m.jerk = rms_jerk(path, dt);
  m.psv_025 = psv25.seconds;
  m.psv_050 = psv50.seconds;
  if (!std::isfinite(m.min_gap)) m.min_gap = 99.0;  // no people in the scene
  if (!std::isfinite(m.min_obstacle_gap)) m.min_obstacle_gap = 99.0;
  if (m.plans > 0) {
    m.mse = sum_mse / m.plans;
    m.hausdorff = sum_haus / m.plans;
  }
  if (!world.info().reference.empty()) {
    const DisplacementError e = reference_error(timed, world.info().reference);
    m.has_reference = true;
    m.ade = e.ade;
    m.fde = e.fde;
  }
  return m;
}

}  // namespace olivia::sim
