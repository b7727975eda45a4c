#include "olivia/sim/expert.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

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

double sq(double x) { return x * x; }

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

struct CostContext {
  const World* world = nullptr;
  const ExpertConfig* cfg = nullptr;
  const std::vector<std::vector<Person>>* people = nullptr;  // per fine step
  double d_pref = 0;
  double w_keep_right = 1.5;
  double dt = 0.1;
  double length = 0;  // of the route
};

// Is the marking within reach of the robot's cues?
bool cue(const CostContext& ctx) { return ctx.cfg->use_visual_cues; }

double rollout_cost(const Rollout& r, const CostContext& ctx) {
  const World& world = *ctx.world;
  const ExpertConfig& cfg = *ctx.cfg;
  const Scene& scene = world.scene();
  const double rr = scene.robot.radius;
  double cost = 0;
  for (std::size_t k = 1; k < r.poses.size(); ++k) {
    const Vec2 p(r.poses[k].x, r.poses[k].y);
    const double v = r.v[k];
    const double wt = ctx.dt * std::pow(0.98, static_cast<double>(k));
    const Vec2 head(std::cos(r.poses[k].phi), std::sin(r.poses[k].phi));
    // Walls, closed doors, objects.
    const double c = obstacle_distance(p, world.obstacles()) - rr;
    if (c < cfg.wall_clearance) cost += 3000 * wt * (1 + (cfg.wall_clearance - c));
    else if (c < 0.4) cost += 2.0 * (0.4 - c) / 0.4 * wt;
    // People, as predicted.
    const auto& people = (*ctx.people)[std::min(k, ctx.people->size() - 1)];
    for (const auto& q : people) {
      const Vec2 rel = p - q.pos;
      const double dist = rel.norm();
      if (dist > 5.0) continue;
      const double gap = dist - rr - q.radius;
      if (gap < 0.05) cost += 20000 * wt;
      const bool vul = cue(ctx) && q.vulnerable();
      const double pref = vul ? cfg.vulnerable_gap : cfg.comfort_gap;
      const double w = vul ? 30.0 : 12.0;
      Vec2 face = Vec2::Zero();
      if (cue(ctx)) face = Vec2(std::cos(q.heading), std::sin(q.heading));
      else if (q.vel.norm() > 0.2) face = q.vel.normalized();
      const double front = 1.0 + 0.6 * std::max(0.0, face.dot(rel / std::max(dist, 1e-6)));
      if (gap < pref) cost += w * front * sq((pref - gap) / pref) * wt;
      const double hard = vul ? cfg.min_gap + 0.3 : cfg.min_gap;
      if (gap < hard) cost += 150.0 * (hard - gap) / hard * wt;
      // Pass people walking along our line on their left (keep right / overtake left).
      const double qs = q.vel.norm();
      if (qs > 0.25 && gap < 2.0 && std::abs(head.dot(q.vel / qs)) > 0.7) {
        const Vec2 u = q.vel / qs;
        const double cross = u.x() * rel.y() - u.y() * rel.x();
        if (cross < 0) cost += 8.0 * (2.0 - gap) / 2.0 * wt;
      }
    }
    // Groups: static ones are recognised by the way their members face (camera);
    // moving ones by walking together (visible to any tracker).
    for (std::size_t g = 0; g < scene.groups.size(); ++g) {
      const Group& grp = scene.groups[g];
      if (!grp.moving && !cue(ctx)) continue;
      Vec2 center = Vec2::Zero();
      int count = 0;
      double radius = 0;
      for (const auto& q : people)
        if (q.group == static_cast<int>(g)) center += q.pos, ++count;
      if (count < 2) continue;
      center /= count;
      for (const auto& q : people)
        if (q.group == static_cast<int>(g)) radius = std::max(radius, (q.pos - center).norm() + q.radius);
      const double dd = (p - center).norm() - radius - rr;
      if (dd < 0) cost += 300 * wt;
      if (dd < cfg.group_margin) cost += 40 * sq((cfg.group_margin - dd) / cfg.group_margin) * wt;
    }
    // Queues: do not cut the line (the people face the same way: camera).
    if (cue(ctx)) {
      for (const auto& qs : world.queues()) {
        for (std::size_t m = 1; m < qs.members.size(); ++m) {
          const Vec2 a = people[qs.members[m - 1]].pos, b = people[qs.members[m]].pos;
          if (segment_distance(p, a, b) - rr < 0.35) cost += 200 * wt;
        }
      }
    }
    for (const auto& m : scene.markings) {
      const double dm = (p - m.position).norm();
      if (!cue(ctx)) break;
      const double depth = m.size + rr + 0.1 - dm;  // graded, so grazing the margin is cheap
      if (m.kind == "wet_floor" && depth > 0) cost += 150 * std::min(1.0, depth / 0.25) * wt;
      if (m.kind == "slow_zone" && dm < m.size + 1.5 && v > 0.5) cost += 40 * sq(v - 0.5) * wt;
    }
    // Blind corners: slow down near them.
    for (const auto& bc : world.info().blind_corners) {
      if ((p - bc).norm() < cfg.blind_corner_radius && v > cfg.blind_corner_speed)
        cost += 60 * sq(v - cfg.blind_corner_speed) * wt;
    }
    // Doorways: people coming through have right of way.
    for (const auto& door : scene.doors) {
      if (door.state == DoorState::kClosed) continue;
      const Vec2 dc = 0.5 * (door.a + door.b);
      if ((p - dc).norm() > 1.1) continue;
      for (const auto& q : people) {
        if (q.vel.norm() > 0.2 && (q.pos - dc).norm() < 1.8) {
          cost += 40 * wt;
          break;
        }
      }
    }
    // Keep right of the lane.
    const double off = std::clamp(r.d[k] - ctx.d_pref, -1.0, 1.0);
    const double taper = std::clamp((ctx.length - r.s[k]) / 2.5, 0.0, 1.0);  // not at the goal
    cost += (off > 0 ? 1.0 : 0.3) * ctx.w_keep_right * sq(off) * wt * taper;
  }
  // Progress: along the route, and straight at the goal over the last stretch.
  const auto to_go = [&](std::size_t k) {
    const double along = ctx.length - r.s[k];
    if (along > 1.5) return along;
    return (Vec2(r.poses[k].x, r.poses[k].y) - ctx.world->info().route.back()).norm();
  };
  cost -= 10.0 * (to_go(0) - to_go(r.poses.size() - 1));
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
  ctx.dt = fine_dt;
  ctx.length = route_length(route);
  const double room = hw > 0 ? std::max(0.0, hw - rr - 0.25) : 1.0;
  // Without a sign: a little right of centre (people are passed on their left by
  // the side rule in rollout_cost); with one: the right lane, firmly.
  ctx.d_pref = sign ? -std::max(0.0, hw > 0 ? hw - rr - 0.15 : 1.0)
                    : -std::min(cfg.keep_right_offset, room);
  ctx.w_keep_right = sign ? 4.0 : 1.0;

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
  ctx.people = &people;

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
  std::vector<Candidate> extra;  // line up with the route on the spot, then go
  for (double sp : {0.25, 0.5, 0.75}) extra.push_back({0.0, false, sp * cfg.v_max, true});
  for (const Candidate& c : extra) {
    Rollout r = roll_candidate(world, c, ctx.d_pref, steps, fine_dt, cfg);
    double cost = rollout_cost(r, ctx) + (previous ? 0.8 * std::abs(c.target - previous->target_offset) +
                                                         0.5 * std::abs(c.speed - previous->speed)
                                                   : 0.0);
    if (cost < best_cost - 1e-9) {
      best_cost = cost;
      best = c;
      best_roll = std::move(r);
    }
  }
  for (double off : offsets) {
    for (int ret = 0; ret < 2; ++ret) {
      for (double sp : speeds) {
        Candidate c{off, ret == 1, sp * cfg.v_max};
        Rollout r = roll_candidate(world, c, ctx.d_pref, steps, fine_dt, cfg);
        double cost = rollout_cost(r, ctx);
        if (previous) {
          cost += 0.8 * std::abs(c.target - previous->target_offset) +
                  0.5 * std::abs(c.speed - previous->speed);
        }
        if (cost < best_cost - 1e-9) {
          best_cost = cost;
          best = c;
          best_roll = std::move(r);
        }
      }
    }
  }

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
