// The expert's critics (expert_cost.hpp): each term of the cost, with its weights.
#include "olivia/sim/expert_cost.hpp"

#include <algorithm>
#include <cmath>

#include "olivia/sim/social_force.hpp"

namespace olivia::sim {
namespace {

double sq(double x) { return x * x; }
// Cues only a camera gives (expert_blind does without them).
bool cues(const CostContext& ctx) { return ctx.cfg->use_visual_cues; }
const ExpertCostWeights& weights(const CostContext& ctx) { return ctx.cfg->weights; }
double robot_radius(const CostContext& ctx) { return ctx.world->scene().robot.radius; }

}  // namespace

double critic_obstacles(const CostStep& st, const CostContext& ctx) {
  const auto& w = weights(ctx);
  const double clearance = ctx.cfg->wall_clearance;
  const double c = obstacle_distance(st.p, ctx.world->obstacles()) - robot_radius(ctx);
  if (c < clearance) return w.obstacle_hit * (1 + (clearance - c));
  if (c < w.obstacle_near_distance) return w.obstacle_near * (w.obstacle_near_distance - c) / w.obstacle_near_distance;
  return 0;
}

double critic_people(const CostStep& st, const CostContext& ctx) {
  const auto& w = weights(ctx);
  const ExpertConfig& cfg = *ctx.cfg;
  const double rr = robot_radius(ctx);
  double cost = 0;
  for (const auto& q : *st.people) {
    const Vec2 rel = st.p - q.pos;
    const double dist = rel.norm();
    if (dist > w.person_reach) continue;
    const double gap = dist - rr - q.radius;
    if (gap < w.person_contact_gap) cost += w.person_contact;
    const bool vul = cues(ctx) && q.vulnerable();
    const double pref = vul ? cfg.vulnerable_gap : cfg.comfort_gap;
    const double ws = vul ? w.personal_space_vulnerable : w.personal_space;
    // the way a person faces is seen by the camera; without it, the way they walk
    Vec2 face = Vec2::Zero();
    if (cues(ctx)) face = Vec2(std::cos(q.heading), std::sin(q.heading));
    else if (q.vel.norm() > 0.2) face = q.vel.normalized();
    const double front = 1.0 + w.facing * std::max(0.0, face.dot(rel / std::max(dist, 1e-6)));
    if (gap < pref) cost += ws * front * sq((pref - gap) / pref);
    const double hard = vul ? cfg.min_gap + w.vulnerable_extra_gap : cfg.min_gap;
    if (gap < hard) cost += w.too_close * (hard - gap) / hard;
    // Pass people walking along our line on their left (keep right / overtake left).
    const double qs = q.vel.norm();
    if (qs > 0.25 && gap < w.pass_on_left_range && std::abs(st.head.dot(q.vel / qs)) > 0.7) {
      const Vec2 u = q.vel / qs;
      const double cross = u.x() * rel.y() - u.y() * rel.x();
      if (cross < 0) cost += w.pass_on_left * (w.pass_on_left_range - gap) / w.pass_on_left_range;
    }
  }
  return cost;
}

// Static groups are recognised by the way their members face (camera); moving ones
// by walking together (visible to any tracker).
double critic_groups(const CostStep& st, const CostContext& ctx) {
  const auto& w = weights(ctx);
  const Scene& scene = ctx.world->scene();
  const auto& people = *st.people;
  double cost = 0;
  for (std::size_t g = 0; g < scene.groups.size(); ++g) {
    if (!scene.groups[g].moving && !cues(ctx)) continue;
    Vec2 center = Vec2::Zero();
    int count = 0;
    double radius = 0;
    for (const auto& q : people)
      if (q.group == static_cast<int>(g)) center += q.pos, ++count;
    if (count < 2) continue;
    center /= count;
    for (const auto& q : people)
      if (q.group == static_cast<int>(g)) radius = std::max(radius, (q.pos - center).norm() + q.radius);
    const double dd = (st.p - center).norm() - radius - robot_radius(ctx);
    const double margin = ctx.cfg->group_margin;
    if (dd < 0) cost += w.group_inside;
    if (dd < margin) cost += w.group_margin * sq((margin - dd) / margin);
  }
  return cost;
}

// Do not cut the line (its people face the same way: camera).
double critic_queues(const CostStep& st, const CostContext& ctx) {
  if (!cues(ctx)) return 0;
  const auto& w = weights(ctx);
  const auto& people = *st.people;
  double cost = 0;
  for (const auto& qs : ctx.world->queues()) {
    for (std::size_t m = 1; m < qs.members.size(); ++m) {
      const Vec2 a = people[qs.members[m - 1]].pos, b = people[qs.members[m]].pos;
      if (segment_distance(st.p, a, b) - robot_radius(ctx) < w.queue_gap) cost += w.queue_cut;
    }
  }
  return cost;
}

double critic_markings(const CostStep& st, const CostContext& ctx) {
  if (!cues(ctx)) return 0;
  const auto& w = weights(ctx);
  double cost = 0;
  for (const auto& m : ctx.world->scene().markings) {
    const double dm = (st.p - m.position).norm();
    const double depth = m.size + robot_radius(ctx) + 0.1 - dm;  // graded, so grazing the margin is cheap
    if (m.kind == "wet_floor" && depth > 0) cost += w.wet_floor * std::min(1.0, depth / 0.25);
    if (m.kind == "slow_zone" && dm < m.size + 1.5 && st.v > w.slow_zone_speed)
      cost += w.slow_zone * sq(st.v - w.slow_zone_speed);
  }
  return cost;
}

double critic_blind_corners(const CostStep& st, const CostContext& ctx) {
  const ExpertConfig& cfg = *ctx.cfg;
  double cost = 0;
  for (const auto& bc : ctx.world->info().blind_corners) {
    if ((st.p - bc).norm() < cfg.blind_corner_radius && st.v > cfg.blind_corner_speed)
      cost += weights(ctx).blind_corner * sq(st.v - cfg.blind_corner_speed);
  }
  return cost;
}

double critic_doorways(const CostStep& st, const CostContext& ctx) {
  double cost = 0;
  for (const auto& door : ctx.world->scene().doors) {
    if (door.state == DoorState::kClosed) continue;
    const Vec2 dc = 0.5 * (door.a + door.b);
    if ((st.p - dc).norm() > 1.1) continue;
    for (const auto& q : *st.people) {
      if (q.vel.norm() > 0.2 && (q.pos - dc).norm() < 1.8) {
        cost += weights(ctx).doorway;
        break;
      }
    }
  }
  return cost;
}

double critic_keep_right(const CostStep& st, const CostContext& ctx) {
  const auto& w = weights(ctx);
  const double off = std::clamp(st.d - ctx.d_pref, -1.0, 1.0);
  const double taper = std::clamp((ctx.length - st.s) / 2.5, 0.0, 1.0);  // not at the goal
  const double weight = ctx.keep_right_sign ? w.keep_right_sign : w.keep_right;
  return (off > 0 ? 1.0 : w.keep_right_to_the_right) * weight * sq(off) * taper;
}

const std::vector<Critic>& expert_critics() {
  static const std::vector<Critic> critics = {
      {"obstacles", critic_obstacles},   {"people", critic_people},
      {"groups", critic_groups},         {"queues", critic_queues},
      {"markings", critic_markings},     {"blind_corners", critic_blind_corners},
      {"doorways", critic_doorways},     {"keep_right", critic_keep_right},
  };
  return critics;
}

double progress_reward(double s0, const Vec2& p0, double s1, const Vec2& p1, const CostContext& ctx) {
  const Vec2 goal = ctx.world->info().route.back();
  const auto to_go = [&](double s, const Vec2& p) {
    const double along = ctx.length - s;
    return along > 1.5 ? along : (p - goal).norm();
  };
  return weights(ctx).progress * (to_go(s0, p0) - to_go(s1, p1));
}

double hysteresis_cost(double target, double speed, const ExpertPlan* previous, const ExpertCostWeights& w) {
  if (!previous) return 0;
  return w.hysteresis_offset * std::abs(target - previous->target_offset) +
         w.hysteresis_speed * std::abs(speed - previous->speed);
}

}  // namespace olivia::sim
