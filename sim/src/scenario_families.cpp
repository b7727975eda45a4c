// The scenario families, each in a local frame: the robot starts at the origin
// facing +x. "Their right" for a person walking towards -x is +y. People in North
// America mostly keep to their right; the families draw that with a probability so
// the side varies by seed.
#include <algorithm>
#include <cmath>

#include "scenario_builder.hpp"

namespace olivia::sim::detail {

namespace {

// A lateral position for someone walking along +-x in a corridor of half width hw:
// mostly on their own right, sometimes anywhere.
double lane_y(Builder& b, double hw, bool walking_minus_x, double p_right = 0.7) {
  const double margin = 0.45;
  const double span = std::max(0.05, hw - margin);
  if (b.rng().bernoulli(p_right)) {
    const double y = b.rng().uniform(0.25, 0.85) * span;
    return walking_minus_x ? y : -y;
  }
  return b.rng().uniform(-span, span);
}

}  // namespace

World build_narrow_hallway(Builder& b) {
  auto& r = b.rng();
  const double hw = r.uniform(0.9, 1.3);
  const double goal = r.uniform(8, 10);
  b.corridor(-3, goal + 8, hw);
  b.maybe_keep_right(0.5, r.uniform(1.5, 3.5), hw);
  b.maybe_wet_floor(0.25, 3.0, 6.0, hw);
  const double x1 = r.uniform(6, 10);
  const double y1 = lane_y(b, hw, true, 0.6);
  const Kind k1 = b.random_kind(0.3);
  b.walker({x1, y1}, {{-8, y1}}, b.speed_for(k1), k1);
  const bool abreast = r.bernoulli(0.3);
  const double x2 = abreast ? x1 + r.uniform(-0.2, 0.2) : x1 + r.uniform(1.2, 3.0);
  double y2 = abreast ? (y1 > 0 ? y1 - 0.7 : y1 + 0.7) : lane_y(b, hw, true, 0.6);
  y2 = std::clamp(y2, -hw + 0.35, hw - 0.35);
  const Kind k2 = b.random_kind(0.2);
  b.walker({x2, y2}, {{-8, y2}}, abreast ? b.scene().people[0].vel.norm() : b.speed_for(k2),
           abreast ? Kind::kAdult : k2);
  return b.finish({{0, 0}, {goal, 0}});
}

World build_blind_corner(Builder& b) {
  auto& r = b.rng();
  const double hw = r.uniform(0.9, 1.4);
  const double c = r.uniform(5, 7);
  const double s = r.bernoulli(0.5) ? 1.0 : -1.0;  // +1: the corridor turns left
  const double g = r.uniform(4, 6);
  const auto P = [s](double x, double y) { return Vec2(x, s * y); };
  b.wall(P(-3, -hw), P(c + hw, -hw));
  b.wall(P(c + hw, -hw), P(c + hw, g + 4));
  b.wall(P(-3, hw), P(c - hw, hw));
  b.wall(P(c - hw, hw), P(c - hw, g + 4));
  b.info().corridor_half_width = hw;
  b.info().blind_corners.push_back(P(c - hw, hw));
  if (r.bernoulli(0.4)) b.marking("slow_zone", P(c - 1.2, 0), 0, true, 0.5);
  b.maybe_keep_right(0.35, r.uniform(1.0, 3.0), hw);
  // Someone comes round the corner towards the robot, timed to meet near it.
  const int n = r.bernoulli(0.35) ? 2 : 1;
  double prev_start = -1e9;
  for (int i = 0; i < n; ++i) {
    const Kind k = b.random_kind(0.3);
    const double speed = b.speed_for(k);
    const double t_meet = r.uniform(0.6, 1.3) * c / 0.8;
    double start = std::clamp(speed * t_meet - hw, 1.5 + hw, g + 3.5);
    if (start < prev_start + 1.5) start = prev_start + r.uniform(1.5, 3.0);
    prev_start = start;
    // Walking towards -y (in the left-turn frame) their right is -x; then along -x, +y.
    const double xr = r.bernoulli(0.65) ? -r.uniform(0.1, 0.5) * hw : r.uniform(-0.5, 0.5) * hw;
    const double yr = r.bernoulli(0.65) ? r.uniform(0.1, 0.5) * hw : r.uniform(-0.5, 0.5) * hw;
    b.walker(P(c + xr, start), {P(c + xr, yr), P(-8, yr)}, speed, k);
  }
  return b.finish({{0, 0}, {c, 0}, P(c, g)});
}

World build_static_groups(Builder& b) {
  auto& r = b.rng();
  const double hw = r.uniform(3.0, 4.5);
  const double goal = r.uniform(9, 11);
  b.corridor(-3, goal + 5, hw);
  b.furnish(0, goal + 3, hw, 3);
  b.maybe_wet_floor(0.2, 5.0, 7.5, 1.5);
  b.static_group({r.uniform(3.0, 4.5), r.uniform(-0.6, 0.6)}, r.uniform_int(2, 4), r.uniform(0.45, 0.7));
  const double side = r.bernoulli(0.5) ? 1.0 : -1.0;
  b.static_group({r.uniform(6.5, 8.0), side * r.uniform(0.6, 2.0)}, r.uniform_int(2, 4),
                 r.uniform(0.45, 0.7));
  for (int i = 0; i < 3; ++i) {
    const Kind k = b.random_kind(0.2);
    const double v = b.speed_for(k);
    const int mode = r.uniform_int(0, 2);
    if (mode == 0) {  // oncoming
      const double y = lane_y(b, 2.0, true);
      b.walker({r.uniform(7, 13), y}, {{-8, y}}, v, k);
    } else if (mode == 1) {  // crossing
      const double dir = r.bernoulli(0.5) ? 1.0 : -1.0;
      const double x = r.uniform(1.5, 8.5);
      const double y0 = -dir * r.uniform(1.5, hw - 0.5);
      b.walker({x, y0}, {{x + r.uniform(-1, 1), dir * (hw - 0.5)}, {x + (r.bernoulli(0.5) ? 20 : -20), dir * (hw - 0.5)}}, v, k);
    } else {  // same direction, ahead
      const double y = lane_y(b, 2.0, false);
      b.walker({r.uniform(1.5, 4), y}, {{goal + 20, y}}, std::min(v, 0.9), k);
    }
  }
  return b.finish({{0, 0}, {goal, 0}});
}

World build_dynamic_groups(Builder& b) {
  auto& r = b.rng();
  const double hw = r.uniform(2.5, 4.0);
  const double goal = r.uniform(9, 11);
  b.corridor(-3, goal + 6, hw);
  b.furnish(0, goal + 3, hw, 2);
  b.maybe_keep_right(0.3, r.uniform(1.0, 3.0), hw);
  const double ya = lane_y(b, 1.5, true);
  b.moving_group({r.uniform(8, 12), ya}, {{-8, ya}}, r.uniform_int(2, 3), r.uniform(0.8, 1.2));
  if (r.bernoulli(0.5)) {
    const double yb = lane_y(b, 1.5, false);
    b.moving_group({r.uniform(1.8, 3.0), yb}, {{goal + 20, yb}}, r.uniform_int(2, 3),
                   r.uniform(0.55, 0.85));
  } else {
    const double dir = r.bernoulli(0.5) ? 1.0 : -1.0;
    const double x = r.uniform(4, 7);
    b.moving_group({x, -dir * (hw - 0.6)}, {{x, dir * (hw - 0.6)}, {x + 20, dir * (hw - 0.6)}},
                   2, r.uniform(0.8, 1.1));
  }
  for (int i = 0; i < 2; ++i) {
    const Kind k = b.random_kind(0.2);
    const double y = lane_y(b, 1.5, true);
    b.walker({r.uniform(5, 13), y}, {{-8, y}}, b.speed_for(k), k);
  }
  return b.finish({{0, 0}, {goal, 0}});
}

World build_doorway(Builder& b) {
  auto& r = b.rng();
  const double hw = r.uniform(1.6, 2.5);
  const double d = r.uniform(3.5, 5.0);
  b.corridor(-3, d + 7, hw);
  const double roll = r.uniform();
  const DoorState state = roll < 0.6 ? DoorState::kOpen
                          : roll < 0.85 ? DoorState::kHalfOpen : DoorState::kClosed;
  // A half-open door blocks 40% of its gap (the hinge side, door.a), so it is wider.
  const double wd = state == DoorState::kHalfOpen ? r.uniform(1.5, 1.8) : r.uniform(1.1, 1.5);
  std::vector<double> gaps;  // door centres, the first is the one drawn with `state`
  double y_open;
  if (state == DoorState::kClosed) {
    const double side = r.bernoulli(0.5) ? 1.0 : -1.0;
    gaps = {-side * 0.5 * hw, side * 0.5 * hw};
    y_open = gaps[1];
  } else {
    gaps = {r.uniform(-0.3, 0.3) * hw};
    y_open = gaps[0];
  }
  std::sort(gaps.begin(), gaps.end());
  double y = -hw;
  for (double g : gaps) {
    b.wall({d, y}, {d, g - wd / 2});
    y = g + wd / 2;
  }
  b.wall({d, y}, {d, hw});
  for (double g : gaps) {
    Door door;
    door.a = {d, g - wd / 2};
    door.b = {d, g + wd / 2};
    door.state = (state == DoorState::kClosed && g != y_open) ? DoorState::kClosed
                 : (state == DoorState::kClosed ? DoorState::kOpen : state);
    b.scene().doors.push_back(door);
  }
  if (state == DoorState::kHalfOpen) y_open += 0.2 * wd;  // the free part's centre
  // Someone comes through the door towards the robot (usually).
  if (r.bernoulli(0.8)) {
    const Kind k = b.random_kind(0.3);
    const double v = b.speed_for(k);
    const double start = std::clamp(v * r.uniform(0.7, 1.3) * d / 0.8 - 1.0, 1.5, 6.0);
    const double yo = y_open + r.uniform(-0.15, 0.15);
    b.walker({d + start, yo + r.uniform(-0.5, 0.5)}, {{d + 0.7, yo}, {d - 0.8, yo}, {-8, r.uniform(-1, 1)}},
             v, k);
  }
  if (r.bernoulli(0.3)) {  // someone on the far side walking across
    const double x = d + r.uniform(1.5, 3.0);
    b.walker({x, -hw + 0.5}, {{x, hw - 0.5}, {d + 20, hw - 0.5}}, b.speed_for(Kind::kAdult));
  }
  const double g = r.uniform(3.0, 4.0);
  return b.finish({{0, 0}, {d - 1.2, y_open}, {d + 1.2, y_open}, {d + g, y_open}});
}

World build_crossing_flow(Builder& b) {
  auto& r = b.rng();
  const double hw = r.uniform(3.5, 5.0);
  const double goal = r.uniform(8, 10);
  b.corridor(-3, goal + 5, hw);
  b.maybe_wet_floor(0.2, 2.0, 6.0, 1.2);
  const int n = r.uniform_int(3, 6);
  for (int i = 0; i < n; ++i) {
    const Kind k = b.random_kind(0.25);
    const double v = b.speed_for(k);
    const double dir = r.bernoulli(0.5) ? 1.0 : -1.0;
    const double x = r.uniform(2.0, goal - 1.5);
    const double t_robot = x / 0.8 * r.uniform(0.6, 1.4);
    const double far = hw - 0.5;
    const double dist = std::clamp(v * t_robot, 1.0, far);
    const double wait = std::max(0.0, t_robot - dist / v);
    const Vec2 start(x, -dir * dist);
    const int id = b.walker(start, {start, {x, dir * far}, {x + (r.bernoulli(0.5) ? 20 : -20), dir * far}}, v, k);
    b.set_wait(id, 0, wait);
    b.scene().people[id].heading = dir * kPi / 2;  // facing across, about to go
    b.scene().people[id].vel = Vec2::Zero();
  }
  return b.finish({{0, 0}, {goal, 0}});
}

World build_against_traffic(Builder& b) {
  auto& r = b.rng();
  const double hw = r.uniform(1.2, 1.7);
  const double goal = r.uniform(8, 10);
  b.corridor(-3, goal + 10, hw);
  b.maybe_keep_right(0.5, r.uniform(1.0, 3.0), hw);
  const int n = r.uniform_int(3, 5);
  double x = r.uniform(3.0, 5.0);
  for (int i = 0; i < n; ++i) {
    const Kind k = b.random_kind(0.2);
    const double y = lane_y(b, hw, true, 0.7);
    b.walker({x, y}, {{-8, y}}, b.speed_for(k), k);
    x += r.uniform(1.5, 3.0);
  }
  if (r.bernoulli(0.4)) {  // someone ahead going the robot's way, slowly, on the right
    const Kind k = b.random_kind(0.4);
    const double y = -r.uniform(0.2, 0.6) * (hw - 0.4);
    b.walker({r.uniform(1.5, 2.5), y}, {{goal + 10, y}}, std::min(0.7, b.speed_for(k)), k);
  }
  return b.finish({{0, 0}, {goal, 0}});
}

World build_overtaking(Builder& b) {
  auto& r = b.rng();
  const double hw = r.uniform(1.0, 1.6);
  const double goal = r.uniform(9, 11);
  b.corridor(-3, goal + 10, hw);
  b.maybe_keep_right(0.3, r.uniform(1.0, 3.0), hw);
  const Kind k = b.random_kind(0.5);
  const double v = k == Kind::kAdult ? r.uniform(0.45, 0.65) : std::min(0.6, b.speed_for(k));
  const double y = r.uniform(-0.4, 0.2) * (hw - 0.3);
  b.walker({r.uniform(1.5, 3.0), y}, {{goal + 12, y}}, v, k);
  if (r.bernoulli(0.5)) {  // oncoming: blocks the passing lane for a while
    const Kind ko = b.random_kind(0.15);
    const double yo = lane_y(b, hw, true, 0.8);
    b.walker({r.uniform(6, 11), yo}, {{-8, yo}}, b.speed_for(ko), ko);
  }
  return b.finish({{0, 0}, {goal, 0}});
}

World build_wet_floor_hallway(Builder& b) {
  auto& r = b.rng();
  const double hw = r.uniform(1.1, 1.6);
  const double goal = r.uniform(8, 10);
  b.corridor(-3, goal + 8, hw);
  // Anywhere across, but always leaving a lane of at least 1.1 m on one side.
  const double size = r.uniform(0.4, 0.7);
  const double lo = std::max(0.0, 1.1 + size - hw), hi = std::max(lo, hw - size);
  const double yw = (r.bernoulli(0.5) ? 1.0 : -1.0) * r.uniform(lo, hi);
  b.marking("wet_floor", {r.uniform(3.0, 5.5), yw}, r.uniform(-kPi, kPi), true, size);
  b.maybe_keep_right(0.3, r.uniform(1.0, 2.5), hw);
  const int n = r.uniform_int(0, 2);
  for (int i = 0; i < n; ++i) {
    const Kind k = b.random_kind(0.2);
    const double y = lane_y(b, hw, true);
    b.walker({r.uniform(7, 12), y}, {{-8, y}}, b.speed_for(k), k);
  }
  return b.finish({{0, 0}, {goal, 0}});
}

World build_queue(Builder& b) {
  auto& r = b.rng();
  const double hw = r.uniform(1.6, 2.2);
  const double q = r.uniform(7, 8.5);
  const double goal = q + r.uniform(2, 3);
  b.corridor(-3, goal + 8, hw);
  const double side = r.bernoulli(0.65) ? -1.0 : 1.0;  // mostly on the robot's right
  const double yq = side * (hw - r.uniform(0.5, 0.7));
  b.object("counter", {q + 0.4, side * (hw - 0.35)}, {0.3, 0.35}, 0, 1.0);
  b.marking("queue_here", {q - 0.6, yq}, 0, true, 0.4);
  const int n = r.uniform_int(3, 6);
  const double spacing = r.uniform(0.9, 1.5);
  b.queue({q - 0.6, yq}, {1, 0}, n, spacing, {goal + 8, yq * 0.5});
  if (r.bernoulli(0.5)) {  // someone coming the other way in the free lane
    const Kind k = b.random_kind(0.2);
    const double y = -side * r.uniform(0.1, 0.8) * (hw - 0.45);
    b.walker({q + r.uniform(1.5, 4.0), y}, {{-8, y}}, b.speed_for(k), k);
  }
  return b.finish({{0, 0}, {goal, 0}});
}

World build_yield_to_vulnerable(Builder& b) {
  auto& r = b.rng();
  const double hw = r.uniform(1.6, 2.5);
  const double goal = r.uniform(8, 10);
  b.corridor(-3, goal + 6, hw);
  // A person crossing the robot's path, vulnerable most of the time.
  const Kind k = r.bernoulli(0.7) ? static_cast<Kind>(r.uniform_int(1, 4)) : Kind::kAdult;
  const double v = b.speed_for(k);
  const double dir = r.bernoulli(0.5) ? 1.0 : -1.0;
  const double x = r.uniform(3.0, 5.0);
  const double far = hw - 0.4;
  const double dist = std::clamp(v * x / 0.8 * r.uniform(0.5, 1.0), 0.8, far);
  b.walker({x, -dir * dist}, {{x, dir * far}, {x + (r.bernoulli(0.5) ? 20 : -20), dir * far}}, v, k);
  if (r.bernoulli(0.5)) {  // and someone coming along the corridor
    const Kind ko = r.bernoulli(0.6) ? static_cast<Kind>(r.uniform_int(1, 4)) : Kind::kAdult;
    const double y = lane_y(b, hw, true);
    b.walker({r.uniform(7, 11), y}, {{-8, y}}, b.speed_for(ko), ko);
  }
  return b.finish({{0, 0}, {goal, 0}});
}

}  // namespace olivia::sim::detail
