#include "olivia/sim/scenarios.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>

#include "olivia/sim/replay.hpp"
#include "scenario_builder.hpp"

namespace olivia::sim {

namespace detail {

namespace {

const std::vector<Color>& shirt_palette() {
  static const std::vector<Color> p = {
      {200, 30, 30},  {30, 60, 170},  {30, 140, 60},  {230, 200, 40}, {240, 240, 240},
      {30, 30, 30},   {130, 40, 150}, {240, 130, 30}, {90, 170, 210}, {150, 90, 50},
      {220, 120, 160}, {110, 110, 110}};
  return p;
}
const std::vector<Color>& trouser_palette() {
  static const std::vector<Color> p = {{30, 30, 40},   {40, 60, 110}, {90, 80, 60},
                                       {60, 60, 60},   {150, 130, 100}, {20, 20, 20},
                                       {100, 30, 30}};
  return p;
}

Vec2 rotate(const Vec2& v, double yaw) {
  const double c = std::cos(yaw), s = std::sin(yaw);
  return {c * v.x() - s * v.y(), s * v.x() + c * v.y()};
}

}  // namespace

Builder::Builder(std::string_view family, std::uint64_t seed) : rng_(family, seed) {
  scene_.scenario = std::string(family);
  scene_.seed = seed;
  info_.family = std::string(family);
  info_.held_out = is_held_out(family);
  scene_.light = rng_.uniform(0.6, 1.3);
  const int f = rng_.uniform_int(0, 3);
  static const Color floors[] = {{170, 165, 155}, {120, 110, 100}, {190, 190, 195}, {150, 120, 90}};
  scene_.floor = floors[f];
}

Color Builder::shirt() { return shirt_palette()[rng_.uniform_int(0, int(shirt_palette().size()) - 1)]; }
Color Builder::trousers() {
  return trouser_palette()[rng_.uniform_int(0, int(trouser_palette().size()) - 1)];
}

void Builder::wall(Vec2 a, Vec2 b) {
  static const Color walls[] = {{200, 200, 190}, {220, 210, 180}, {180, 190, 200}, {210, 200, 210}};
  Wall w;
  w.a = a;
  w.b = b;
  w.color = walls[static_cast<std::size_t>(scene_.seed % 4)];
  scene_.walls.push_back(w);
}

void Builder::corridor(double x0, double x1, double half_width) {
  wall({x0, half_width}, {x1, half_width});
  wall({x0, -half_width}, {x1, -half_width});
  info_.corridor_half_width = half_width;
}

void Builder::object(const std::string& kind, Vec2 c, Vec2 half, double yaw, double height) {
  Object o;
  o.kind = kind;
  o.center = c;
  o.half_extent = half;
  o.yaw = yaw;
  o.height = height;
  static const std::map<std::string, Color> colors = {
      {"bench", {120, 80, 40}}, {"plant", {40, 130, 50}}, {"bin", {70, 70, 80}},
      {"pillar", {190, 190, 190}}, {"desk", {150, 110, 70}}, {"cart", {170, 170, 180}},
      {"counter", {110, 90, 140}}};
  const auto it = colors.find(kind);
  if (it != colors.end()) o.color = it->second;
  scene_.objects.push_back(o);
}

void Builder::marking(const std::string& kind, Vec2 pos, double yaw, bool on_floor, double size) {
  Marking m;
  m.kind = kind;
  m.position = pos;
  m.yaw = yaw;
  m.on_floor = on_floor;
  m.size = size;
  if (kind == "keep_right") m.color = {30, 90, 200};
  if (kind == "wet_floor") m.color = {245, 210, 0};
  if (kind == "slow_zone") m.color = {230, 120, 20};
  if (kind == "queue_here") m.color = {40, 160, 80};
  scene_.markings.push_back(m);
}

Kind Builder::random_kind(double p_vulnerable) {
  if (!rng_.bernoulli(p_vulnerable)) return Kind::kAdult;
  return static_cast<Kind>(rng_.uniform_int(1, 4));
}

double Builder::speed_for(Kind kind) {
  switch (kind) {
    case Kind::kAdult: return rng_.uniform(0.8, 1.5);
    case Kind::kChild: return rng_.uniform(0.6, 1.0);
    case Kind::kCane: return rng_.uniform(0.45, 0.7);
    case Kind::kWalker: return rng_.uniform(0.4, 0.6);
    case Kind::kWheelchair: return rng_.uniform(0.6, 0.9);
  }
  return 1.0;
}

static void apply_kind(Person& p, Kind kind, Rng& rng) {
  p.height = rng.normal_clipped(1.72, 0.08, 1.55, 1.95);
  p.radius = rng.uniform(0.22, 0.28);
  switch (kind) {
    case Kind::kAdult: break;
    case Kind::kChild:
      p.child = true;
      p.height = rng.uniform(1.0, 1.35);
      p.radius = 0.18;
      break;
    case Kind::kCane: p.aid = MobilityAid::kCane; break;
    case Kind::kWalker:
      p.aid = MobilityAid::kWalker;
      p.radius = 0.36;
      break;
    case Kind::kWheelchair:
      p.aid = MobilityAid::kWheelchair;
      p.radius = 0.40;
      p.height = rng.uniform(1.2, 1.4);
      break;
  }
}

int Builder::walker(Vec2 start, std::vector<Vec2> waypoints, double speed, Kind kind, int group) {
  // Do not spawn on top of someone (or inside a static group): step back along the way.
  const Vec2 back = waypoints.empty() || (waypoints.front() - start).norm() < 1e-6
                        ? Vec2(-1, 0)
                        : Vec2(-(waypoints.front() - start).normalized());
  const auto segments = obstacle_segments(scene_);
  const auto clear = [&](const Vec2& c) {
    for (const auto& q : scene_.people)
      if ((q.pos - c).norm() < q.radius + 0.45 + 0.25) return false;
    for (const auto& g : scene_.groups)
      if (!g.moving && (g.center - c).norm() < g.radius + 0.6) return false;
    return obstacle_distance(c, segments) > 0.4;
  };
  const Vec2 original = start;
  for (int k = 0; k < 16; ++k) {
    const Vec2 c = original + (k % 2 == 0 ? 1.0 : -1.0) * 0.5 * ((k + 1) / 2) * back;
    if (clear(c)) {
      start = c;
      break;
    }
  }
  if (!waypoints.empty() && (waypoints.front() - original).norm() < 1e-6) waypoints.front() = start;
  Person p;
  p.id = static_cast<int>(scene_.people.size());
  p.pos = start;
  apply_kind(p, kind, rng_);
  p.shirt = shirt();
  p.trousers = trousers();
  p.group = group;
  const Vec2 to = waypoints.empty() ? Vec2(1, 0) : Vec2(waypoints.front() - start);
  p.heading = std::atan2(to.y(), to.x());
  p.vel = to.norm() > 1e-6 ? Vec2(speed * to.normalized()) : Vec2::Zero();
  p.walking = true;
  PersonIntent in;
  in.waypoints = std::move(waypoints);
  in.wait.assign(in.waypoints.size(), 0.0);
  in.desired_speed = speed;
  in.relaxation = rng_.uniform(0.4, 0.6);
  scene_.people.push_back(p);
  intents_.push_back(in);
  return p.id;
}

int Builder::stander(Vec2 pos, double heading, Kind kind, int group) {
  Person p;
  p.id = static_cast<int>(scene_.people.size());
  p.pos = pos;
  apply_kind(p, kind, rng_);
  p.shirt = shirt();
  p.trousers = trousers();
  p.group = group;
  p.heading = heading;
  p.walking = false;
  PersonIntent in;
  in.stationary = true;
  in.desired_speed = 1.0;
  scene_.people.push_back(p);
  intents_.push_back(in);
  return p.id;
}

int Builder::static_group(Vec2 c, int n, double r) {
  const int g = static_cast<int>(scene_.groups.size());
  Group grp;
  grp.id = g;
  grp.moving = false;
  grp.center = c;
  scene_.groups.push_back(grp);
  if (n >= 2) r = std::max(r, 0.45 / std::sin(kPi / n));
  grp.radius = r + 0.4;
  scene_.groups.back().radius = grp.radius;
  const double phase = rng_.uniform(0, 2 * kPi);
  for (int k = 0; k < n; ++k) {
    const double a = phase + 2 * kPi * k / n + rng_.uniform(-0.2, 0.2);
    const Vec2 pos = c + r * Vec2(std::cos(a), std::sin(a));
    stander(pos, a + kPi + rng_.uniform(-0.15, 0.15), random_kind(0.1), g);
  }
  return g;
}

int Builder::moving_group(Vec2 start, const std::vector<Vec2>& waypoints, int n, double speed) {
  const int g = static_cast<int>(scene_.groups.size());
  Group grp;
  grp.id = g;
  grp.moving = true;
  grp.center = start;
  scene_.groups.push_back(grp);
  const Vec2 dir = (waypoints.front() - start).normalized();
  const Vec2 side(-dir.y(), dir.x());
  for (int k = 0; k < n; ++k) {
    const double off = (k - 0.5 * (n - 1)) * 0.65;
    std::vector<Vec2> wps;
    for (const auto& w : waypoints) wps.push_back(w + off * side);
    walker(start + off * side, wps, speed, Kind::kAdult, g);
  }
  return g;
}

QueueSpec& Builder::queue(Vec2 head, Vec2 dir, int n, double spacing, Vec2 exit) {
  QueueSpec q;
  q.head = head;
  q.dir = dir.normalized();
  q.spacing = spacing;
  q.exit = exit;
  q.service_time = rng_.uniform(5.0, 9.0);
  q.timer = rng_.uniform(0.0, 3.0);
  const double heading = std::atan2(q.dir.y(), q.dir.x());
  for (int k = 0; k < n; ++k) {
    const Vec2 slot = head - q.dir * (spacing * k);
    const Vec2 pos = slot + Vec2(rng_.uniform(-0.05, 0.05), rng_.uniform(-0.08, 0.08));
    const int id = walker(pos, {slot}, rng_.uniform(0.8, 1.1), random_kind(0.15));
    scene_.people[id].heading = heading + rng_.uniform(-0.2, 0.2);
    scene_.people[id].vel = Vec2::Zero();
    scene_.people[id].walking = false;
    q.members.push_back(id);
  }
  queues_.push_back(q);
  return queues_.back();
}

bool Builder::maybe_keep_right(double p, double x, double half_width) {
  if (!rng_.bernoulli(p)) return false;
  marking("keep_right", {x, -half_width + 0.05}, kPi, false);  // faces the robot
  return true;
}

bool Builder::maybe_wet_floor(double p, double x0, double x1, double half_width) {
  if (!rng_.bernoulli(p)) return false;
  // Against one wall, always leaving a lane of at least 1.1 m to walk round it.
  const double side = rng_.bernoulli(0.5) ? 1.0 : -1.0;
  const double margin = rng_.uniform(0.0, 0.2);
  double size = rng_.uniform(0.35, 0.65);
  size = std::min(size, 0.5 * (2 * half_width - margin - 1.1));
  if (size < 0.25) return false;
  const double y = side * (half_width - size - margin);
  marking("wet_floor", {rng_.uniform(x0, x1), y}, rng_.uniform(-kPi, kPi), true, size);
  return true;
}

void Builder::furnish(double x0, double x1, double half_width, int max_count) {
  const int n = rng_.uniform_int(0, max_count);
  static const char* kinds[] = {"bench", "plant", "bin"};
  for (int i = 0; i < n; ++i) {
    const std::string kind = kinds[rng_.uniform_int(0, 2)];
    const double side = rng_.bernoulli(0.5) ? 1.0 : -1.0;
    const Vec2 half = kind == "bench" ? Vec2(0.6, 0.2) : Vec2(0.2, 0.2);
    const double h = kind == "bench" ? 0.45 : (kind == "plant" ? 1.1 : 0.8);
    object(kind, {rng_.uniform(x0, x1), side * (half_width - half.y() - 0.02)}, half, 0, h);
  }
}

World Builder::finish(std::vector<Vec2> route, double time_limit) {
  // Route length sets the time limit unless given.
  double len = 0;
  for (std::size_t i = 1; i < route.size(); ++i) len += (route[i] - route[i - 1]).norm();
  info_.time_limit = time_limit > 0 ? time_limit : len / 0.35 + 15.0;
  // Place the scene at a seeded pose.
  const double yaw = rng_.uniform(-kPi, kPi);
  const Vec2 t(rng_.uniform(-20, 20), rng_.uniform(-20, 20));
  const auto tf = [&](const Vec2& p) { return Vec2(rotate(p, yaw) + t); };
  for (auto& w : scene_.walls) w.a = tf(w.a), w.b = tf(w.b);
  for (auto& d : scene_.doors) d.a = tf(d.a), d.b = tf(d.b);
  for (auto& o : scene_.objects) o.center = tf(o.center), o.yaw += yaw;
  for (auto& m : scene_.markings) m.position = tf(m.position), m.yaw += yaw;
  for (auto& p : scene_.people) p.pos = tf(p.pos), p.vel = rotate(p.vel, yaw), p.heading += yaw;
  for (auto& g : scene_.groups) g.center = tf(g.center);
  for (auto& in : intents_)
    for (auto& w : in.waypoints) w = tf(w);
  for (auto& q : queues_) q.head = tf(q.head), q.dir = rotate(q.dir, yaw), q.exit = tf(q.exit);
  for (auto& r : route) r = tf(r);
  for (auto& c : info_.blind_corners) c = tf(c);
  info_.route = route;
  scene_.robot.pose = {t.x(), t.y(), yaw};
  scene_.robot.v = scene_.robot.omega = 0;
  scene_.goal = route.back();
  World world(std::move(scene_), std::move(intents_), std::move(info_));
  world.queues() = std::move(queues_);
  return world;
}

}  // namespace detail

namespace {

using BuildFn = World (*)(detail::Builder&);
// Where a family belongs: a split (training or held out), or the replays of real
// people, which are in no split.
enum class Category { kTraining, kHeldOut, kReplay };
struct FamilyEntry {
  std::string name;
  BuildFn build;
  Category category;
};

World build_replay_test(detail::Builder& b) {
  return make_replay_world(load_replay_recordings(), ReplayPart::kTest, b.scene().seed);
}
World build_replay_train(detail::Builder& b) {
  return make_replay_world(load_replay_recordings(), ReplayPart::kTrain, b.scene().seed);
}

const std::vector<FamilyEntry>& family_table() {
  using C = Category;
  static const std::vector<FamilyEntry> t = {
      {"narrow_hallway", detail::build_narrow_hallway, C::kTraining},
      {"blind_corner", detail::build_blind_corner, C::kTraining},
      {"static_groups_dynamic_people", detail::build_static_groups, C::kTraining},
      {"dynamic_groups_dynamic_people", detail::build_dynamic_groups, C::kTraining},
      {"doorway", detail::build_doorway, C::kTraining},
      {"crossing_flow", detail::build_crossing_flow, C::kTraining},
      {"against_traffic", detail::build_against_traffic, C::kTraining},
      {"overtaking", detail::build_overtaking, C::kTraining},
      {"wet_floor_hallway", detail::build_wet_floor_hallway, C::kTraining},
      {"queue", detail::build_queue, C::kHeldOut},
      {"yield_to_vulnerable", detail::build_yield_to_vulnerable, C::kHeldOut},
      {"replay", build_replay_test, C::kReplay},
      {"replay_train", build_replay_train, C::kReplay},
  };
  return t;
}

const FamilyEntry* find_family(std::string_view family) {
  for (const auto& e : family_table())
    if (e.name == family) return &e;
  return nullptr;
}

}  // namespace

const std::vector<std::string>& scenario_families() {
  static const std::vector<std::string> names = families_in_split(FamilySplit::kAll);
  return names;
}

const std::vector<std::string>& replay_families() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> n;
    for (const auto& e : family_table())
      if (e.category == Category::kReplay) n.push_back(e.name);
    return n;
  }();
  return names;
}

const std::vector<std::string>& paper_families() {
  static const std::vector<std::string> names = {"narrow_hallway", "blind_corner",
                                                 "static_groups_dynamic_people",
                                                 "dynamic_groups_dynamic_people"};
  return names;
}

std::vector<std::string> families_in_split(FamilySplit split) {
  std::vector<std::string> out;
  for (const auto& e : family_table()) {
    if (e.category == Category::kReplay) continue;
    const bool held_out = e.category == Category::kHeldOut;
    if (split == FamilySplit::kAll || (split == FamilySplit::kHeldOut) == held_out)
      out.push_back(e.name);
  }
  return out;
}

bool is_held_out(std::string_view family) {
  const FamilyEntry* e = find_family(family);
  return e && e->category == Category::kHeldOut;
}

bool is_replay(std::string_view family) {
  const FamilyEntry* e = find_family(family);
  return e && e->category == Category::kReplay;
}

bool is_family(std::string_view family) { return find_family(family) != nullptr; }

World make_world(std::string_view family, std::uint64_t seed) {
  if (const FamilyEntry* e = find_family(family)) {
    detail::Builder b(family, seed);
    return e->build(b);
  }
  std::string known;
  for (const auto& e : family_table()) known += (known.empty() ? "" : ", ") + e.name;
  throw SimError(ErrorKind::kInvalidArgument,
                 "unknown scenario family '" + std::string(family) + "' (known: " + known + ")");
}

std::vector<std::string> expand_families(std::string_view spec) {
  if (spec == "paper4") return paper_families();
  if (spec == "all") return scenario_families();
  if (spec == "train") return families_in_split(FamilySplit::kTraining);
  if (spec == "held_out" || spec == "novel") return families_in_split(FamilySplit::kHeldOut);
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start <= spec.size()) {
    const std::size_t comma = spec.find(',', start);
    const std::string_view one =
        spec.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start);
    if (!is_family(one))
      make_world(one, 0);  // throws with the list of known families
    out.emplace_back(one);
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return out;
}

}  // namespace olivia::sim
