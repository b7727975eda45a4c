#include "olivia/sim/expert.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "olivia/sim/expert_cost.hpp"
#include "olivia/sim/route.hpp"

namespace olivia::sim {

namespace {

constexpr int kPoses = 10;        // future poses in a trajectory

struct Candidate {
  double target = 0;     // lateral offset to reach, m (left positive)
  bool returns = false;  // go back to the lane after half the horizon
  double speed = 0;      // cruise speed, m/s
  bool align = false;    // turn on the spot towards the carrot before driving
};

struct Rollout {
  std::vector<Pose2> poses;  // fine poses, index 0 = now
  std::vector<double> v;     // speed at each fine pose
  std::vector<double> d;     // lateral offset from the route at each fine pose
  std::vector<double> s;     // arc length at each fine pose
  double omega0 = 0;
};

// Unicycle following a carrot on the offset route (pure pursuit), fine steps of dt.
// Centres of the doorways one can pass (open or half-open).
std::vector<Vec2> passable_doors(const Scene& scene) {
  std::vector<Vec2> out;
  for (const auto& d : scene.doors)
    if (d.state != DoorState::kClosed) out.push_back(0.5 * (d.a + d.b));
  return out;
}

Rollout roll_candidate(const World& world, const Candidate& c, double d_home, int steps, double dt,
                       const ExpertConfig& cfg) {
  const auto& route = world.info().route;
  const std::vector<Vec2> doors = passable_doors(world.scene());
  const double length = route_length(route);
  const Robot& robot = world.scene().robot;
  Rollout out;
  Pose2 pose = robot.pose;
  double v = std::max(0.0, robot.v);
  const double half = 0.5 * steps * dt;
  bool aligned = false;
  auto record = [&](const Pose2& p, double speed) {
    const RouteProjection pr = project_on_route(route, Vec2(p.x, p.y));
    out.poses.push_back(p);
    out.v.push_back(speed);
    out.d.push_back(pr.d);
    out.s.push_back(pr.s);
  };
  record(pose, v);
  for (int k = 1; k <= steps; ++k) {
    const double t = k * dt;
    const Vec2 pos(pose.x, pose.y);
    const RouteProjection pr = project_on_route(route, pos);
    const double remaining = std::max(0.0, length - pr.s);
    double d = (c.returns && t > half) ? d_home : c.target;
    d *= std::clamp((remaining - 0.3) / 2.5, 0.0, 1.0);  // come back to the route at the goal
    for (const auto& dc : doors) {  // and through doorways, on the route
      const double look_d = (route_point(route, pr.s + 1.0) - dc).norm();
      d *= std::clamp((std::min(look_d, (pos - dc).norm()) - 0.6) / 1.5, 0.0, 1.0);
    }
    const double look = 1.0 + 0.6 * v;
    const Vec2 carrot = pr.s + look >= length ? Vec2(route.back())
                                              : route_offset_point(route, pr.s + look, d);
    const double to_goal = (Vec2(route.back()) - pos).norm();
    double v_des = std::min(c.speed, std::sqrt(2.0 * cfg.a_max * std::max(0.0, to_goal - 0.05)));
    const Vec2 rel = carrot - pos;
    const double alpha = wrap_angle(std::atan2(rel.y(), rel.x()) - pose.phi);
    // Turn on the spot when far off the carrot's bearing (or, for an aligning
    // candidate, until lined up once).
    const bool spin = to_goal > 0.3 && (std::abs(alpha) > 0.9 || (c.align && !aligned && std::abs(alpha) > 0.12));
    if (!spin) aligned = true;
    if (spin) v_des = 0;
    v += std::clamp(v_des - v, -cfg.a_max * dt, cfg.a_max * dt);
    const double ld = std::max(0.3, rel.norm());
    double omega = spin || v < 0.05 ? (to_goal > 0.3 ? 1.5 * alpha : 0.0)
                                     : v * 2.0 * std::sin(alpha) / ld;
    omega = std::clamp(omega, -1.2, 1.2);
    if (k == 1) out.omega0 = omega;
    const double mid = pose.phi + 0.5 * omega * dt;
    pose.x += v * dt * std::cos(mid);
    pose.y += v * dt * std::sin(mid);
    pose.phi = wrap_angle(pose.phi + omega * dt);
    record(pose, v);
  }
  return out;
}

// The cost of a rollout: the critics (expert_cost.hpp) summed over its fine steps,
// each step's sum scaled by dt and the discount, less the reward for progress.
double rollout_cost(const Rollout& r, const CostContext& ctx, const std::vector<std::vector<Person>>& people,
                    double dt) {
  const auto& critics = expert_critics();
  double cost = 0;
  for (std::size_t k = 1; k < r.poses.size(); ++k) {
    CostStep st;
    st.p = Vec2(r.poses[k].x, r.poses[k].y);
    st.head = Vec2(std::cos(r.poses[k].phi), std::sin(r.poses[k].phi));
    st.v = r.v[k];
    st.d = r.d[k];
    st.s = r.s[k];
    st.people = &people[std::min(k, people.size() - 1)];
    double step = 0;
    for (const auto& c : critics) step += c.fn(st, ctx);
    cost += step * dt * std::pow(ctx.cfg->weights.discount, static_cast<double>(k));
  }
  const std::size_t last = r.poses.size() - 1;
  cost -= progress_reward(r.s[0], Vec2(r.poses[0].x, r.poses[0].y), r.s[last],
                          Vec2(r.poses[last].x, r.poses[last].y), ctx);
  return cost;
}

bool leader_ahead(const Scene& scene) {
  const Pose2& rp = scene.robot.pose;
  const Vec2 head(std::cos(rp.phi), std::sin(rp.phi));
  for (const auto& q : scene.people) {
    const Vec2 local = world_to_robot(rp, q.pos);
    if (local.x() > 0.3 && local.x() < 3.5 && std::abs(local.y()) < 0.9 && q.vel.dot(head) > 0.2)
      return true;
  }
  return false;
}

}  // namespace

std::vector<std::vector<Person>> predict_people(const World& world, const Trajectory& robot_traj,
                                                double dt) {
  World copy = world;
  const Pose2 origin = world.scene().robot.pose;
  const int per = std::max(1, static_cast<int>(std::lround(dt / world.dt())));
  std::vector<std::vector<Person>> out;
  out.push_back(copy.scene().people);
  for (std::size_t i = 1; i < robot_traj.size(); ++i) {
    Robot r = copy.scene().robot;
    const Vec2 p = robot_to_world(origin, Vec2(robot_traj[i].x, robot_traj[i].y));
    r.pose = {p.x(), p.y(), wrap_angle(origin.phi + robot_traj[i].phi)};
    copy.set_robot(r);
    copy.step(per);
    out.push_back(copy.scene().people);
  }
  return out;
}

Trajectory route_trajectory(const World& world, double offset, double speed,
                            const ExpertConfig& cfg) {
  if (world.info().route.empty())
    throw SimError(ErrorKind::kInvalidArgument, "route_trajectory: the world has no route");
  const int per = std::max(1, static_cast<int>(std::lround(cfg.dt / world.dt())));
  const Rollout r = roll_candidate(world, Candidate{offset, false, speed}, 0.0, per * kPoses,
                                   world.dt(), cfg);
  Trajectory out{};
  const Pose2& o = world.scene().robot.pose;
  for (int i = 1; i <= kPoses; ++i) {
    const Pose2& p = r.poses[i * per];
    const Vec2 local = world_to_robot(o, Vec2(p.x, p.y));
    out[i] = {local.x(), local.y(), wrap_angle(p.phi - o.phi)};
  }
  return out;
}

Action label_action(const Trajectory& trajectory, double dt, double route_turn,
                    double offset_change, bool leader, double v_ref) {
  double len = 0;
  for (std::size_t i = 1; i < trajectory.size(); ++i)
    len += std::hypot(trajectory[i].x - trajectory[i - 1].x, trajectory[i].y - trajectory[i - 1].y);
  const double mean_speed = len / (dt * static_cast<double>(trajectory.size() - 1));
  const double path_turn = trajectory.back().phi;
  if (mean_speed < 0.15 && v_ref >= 0.3) return Action::kStopAndYield;
  if (std::abs(route_turn) > 0.6 && std::abs(path_turn) > 0.5 && route_turn * path_turn > 0)
    return route_turn > 0 ? Action::kTurnLeft : Action::kTurnRight;
  if (offset_change >= 0.3) return Action::kVeerLeft;
  if (offset_change <= -0.3) return Action::kVeerRight;
  if (mean_speed < 0.75 * v_ref && v_ref >= 0.3)
    return leader ? Action::kFollow : Action::kSlowDown;
  return Action::kContinueStraight;
}

ExpertPlan expert_plan(const World& world, const ExpertConfig& cfg, const ExpertPlan* previous) {
  const Scene& scene = world.scene();
  const auto& route = world.info().route;
  if (route.empty()) throw SimError(ErrorKind::kInvalidArgument, "expert_plan: the world has no route");
  const double fine_dt = world.dt();
  const int per = std::max(1, static_cast<int>(std::lround(cfg.dt / fine_dt)));
  const int steps = per * kPoses;

  // Lane preference: keep right, further with a keep_right sign in view.
  const double hw = world.info().corridor_half_width;
  const double rr = scene.robot.radius;
  bool sign = false;
  if (cfg.use_visual_cues) {
    for (const auto& m : scene.markings) sign = sign || m.kind == "keep_right";
  }
  CostContext ctx;
  ctx.world = &world;
  ctx.cfg = &cfg;
  ctx.length = route_length(route);
  const double room = hw > 0 ? std::max(0.0, hw - rr - 0.25) : 1.0;
  // Without a sign: a little right of centre (people are passed on their left by
  // the side rule in rollout_cost); with one: the right lane, firmly.
  ctx.d_pref = sign ? -std::max(0.0, hw > 0 ? hw - rr - 0.15 : 1.0)
                    : -std::min(cfg.keep_right_offset, room);
  ctx.keep_right_sign = sign;

  // The people's future, predicted by rolling the world forward with the robot
  // on its nominal course (keeping right at a steady pace): people react to it
  // as they will in the world.
  const Rollout nominal = roll_candidate(
      world, Candidate{ctx.d_pref, false, std::max(0.6, scene.robot.v) * cfg.v_max}, ctx.d_pref,
      steps, fine_dt, cfg);
  World copy = world;
  std::vector<std::vector<Person>> people;
  people.reserve(steps + 1);
  people.push_back(copy.scene().people);
  for (int k = 0; k < steps; ++k) {
    Robot r = copy.scene().robot;
    r.pose = nominal.poses[k];
    r.v = nominal.v[k];
    copy.set_robot(r);
    copy.step();
    people.push_back(copy.scene().people);
  }

  const double limit = hw > 0 ? std::max(0.0, hw - rr - 0.1) : 2.0;
  std::vector<double> offsets;
  const int n_off = hw > 0 ? 11 : 17;
  for (int i = 0; i < n_off; ++i) offsets.push_back(-limit + 2 * limit * i / (n_off - 1));
  offsets.push_back(ctx.d_pref);
  const RouteProjection now = project_on_route(route, Vec2(scene.robot.pose.x, scene.robot.pose.y));
  offsets.push_back(std::clamp(now.d, -limit, limit));
  static const double speeds[] = {0.0, 0.25, 0.5, 0.75, 1.0};

  double best_cost = std::numeric_limits<double>::infinity();
  Candidate best;
  Rollout best_roll;
  // Rolls candidate c out and keeps it when it costs less than the best so far.
  auto consider = [&](const Candidate& c) {
    Rollout r = roll_candidate(world, c, ctx.d_pref, steps, fine_dt, cfg);
    const double cost = rollout_cost(r, ctx, people, fine_dt) + hysteresis_cost(c.target, c.speed, previous, cfg.weights);
    if (cost < best_cost - 1e-9) {
      best_cost = cost;
      best = c;
      best_roll = std::move(r);
    }
  };
  // Line up with the route on the spot, then go.
  for (double sp : {0.25, 0.5, 0.75}) consider({0.0, false, sp * cfg.v_max, true});
  for (double off : offsets)
    for (int ret = 0; ret < 2; ++ret)
      for (double sp : speeds) consider({off, ret == 1, sp * cfg.v_max});

  ExpertPlan plan;
  plan.cost = best_cost;
  plan.target_offset = best.target;
  plan.speed = best.speed;
  plan.v = best_roll.v[1];
  plan.omega = best_roll.omega0;
  const Pose2& o = scene.robot.pose;
  for (int i = 0; i <= kPoses; ++i) {
    const Pose2& p = best_roll.poses[i * per];
    const Vec2 local = world_to_robot(o, Vec2(p.x, p.y));
    plan.trajectory[i] = {local.x(), local.y(), wrap_angle(p.phi - o.phi)};
  }
  plan.trajectory[0] = {0, 0, 0};
  const Vec2 t0 = route_tangent(route, best_roll.s.front());
  const Vec2 t1 = route_tangent(route, best_roll.s.back() + 0.5);
  const double route_turn = wrap_angle(std::atan2(t1.y(), t1.x()) - std::atan2(t0.y(), t0.x()));
  const double offset_change = best_roll.d.back() - best_roll.d.front();
  const double remaining = route_length(route) - now.s;
  const double v_ref = std::min(cfg.v_max, remaining / (cfg.dt * kPoses));
  // Offsets taken back near the goal or a doorway are not a veer.
  const bool near_end = remaining < 3.0;
  plan.action = label_action(plan.trajectory, cfg.dt, route_turn, near_end ? 0.0 : offset_change,
                             leader_ahead(scene), v_ref);
  return plan;
}

}  // namespace olivia::sim
