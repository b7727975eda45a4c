#include "olivia/sim/world.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "olivia/sim/route.hpp"

namespace olivia::sim {

namespace {

constexpr double kArrive = 0.35;        // m, a waypoint counts as reached
constexpr double kArriveFinal = 0.12;   // m, the last waypoint (people stop there)
constexpr double kTurnRate = 5.0;       // rad/s a body turns towards its motion
constexpr double kWallRange = 2.0;      // m, walls farther away exert nothing
constexpr double kWalking = 0.15;       // m/s, slower counts as standing
constexpr double kTimeSlack = 1e-6;     // s, summed dt steps land this close to a sample

// Index i of the segment [time[i], time[i+1]] holding t (clamped to the ends).
std::size_t segment_of(const TimedPath& path, double t) {
  const auto& ts = path.time;
  if (ts.size() < 2) return 0;
  const auto it = std::upper_bound(ts.begin(), ts.end(), t);
  const std::size_t i = it == ts.begin() ? 0 : static_cast<std::size_t>(it - ts.begin()) - 1;
  return std::min(i, ts.size() - 2);
}

}  // namespace

Vec2 path_position(const TimedPath& path, double t) {
  if (path.empty()) return Vec2::Zero();
  if (t <= path.time.front()) return path.pos.front();
  if (t >= path.time.back()) return path.pos.back();
  const std::size_t i = segment_of(path, t);
  const double span = path.time[i + 1] - path.time[i];
  const double f = span > 0 ? (t - path.time[i]) / span : 0.0;
  return path.pos[i] + f * (path.pos[i + 1] - path.pos[i]);
}

Vec2 path_velocity(const TimedPath& path, double t) {
  if (path.time.size() < 2) return Vec2::Zero();
  const std::size_t i = segment_of(path, t);
  const double span = path.time[i + 1] - path.time[i];
  return span > 0 ? Vec2((path.pos[i + 1] - path.pos[i]) / span) : Vec2(Vec2::Zero());
}

bool path_covers(const TimedPath& path, double t) {
  return !path.empty() && t >= path.time.front() - kTimeSlack && t <= path.time.back() + kTimeSlack;
}

World::World(Scene scene, std::vector<PersonIntent> intents, ScenarioInfo info, WorldConfig config)
    : scene_(std::move(scene)),
      intents_(std::move(intents)),
      info_(std::move(info)),
      config_(config) {
  if (intents_.size() != scene_.people.size())
    throw SimError(ErrorKind::kInvalidArgument, "World: one PersonIntent per person is required");
  if (!(config_.dt > 0)) throw SimError(ErrorKind::kInvalidArgument, "World: dt must be > 0");
  for (auto& in : intents_) {
    in.wait.resize(in.waypoints.size(), 0.0);
    if (in.script.pos.size() != in.script.time.size())
      throw SimError(ErrorKind::kInvalidArgument, "World: a script needs one position per time");
    for (std::size_t k = 1; k < in.script.time.size(); ++k) {
      if (!(in.script.time[k] > in.script.time[k - 1]))
        throw SimError(ErrorKind::kInvalidArgument, "World: a script's times must increase");
    }
  }
  place_scripted(scene_.time);
  refresh_obstacles();
  update_groups();
}

void World::refresh_obstacles() { obstacles_ = obstacle_segments(scene_); }

void World::step(int n) {
  for (int i = 0; i < n; ++i) step();
}

void World::step() {
  const double dt = config_.dt;
  const SocialForceParams& p = config_.force;
  update_queues();
  auto& people = scene_.people;
  const std::size_t n = people.size();
  std::vector<Vec2> acc(n, Vec2::Zero());
  const Vec2 robot_pos(scene_.robot.pose.x, scene_.robot.pose.y);

  for (std::size_t i = 0; i < n; ++i) {
    Person& me = people[i];
    PersonIntent& in = intents_[i];
    if (in.stationary || in.scripted()) continue;
    // Goal-driving force towards the current waypoint.
    Vec2 desired = Vec2::Zero();
    if (in.wait_left > 0) {
      in.wait_left -= dt;
    } else if (in.next < in.waypoints.size()) {
      const bool last = in.next + 1 == in.waypoints.size() && !in.loop;
      Vec2 to = in.waypoints[in.next] - me.pos;
      double dist = to.norm();
      if (dist < (last ? kArriveFinal : kArrive)) {
        in.wait_left = in.wait[in.next];
        if (!last) {
          in.next = in.loop ? (in.next + 1) % in.waypoints.size() : in.next + 1;
          to = in.waypoints[in.next] - me.pos;
          dist = to.norm();
        }
      }
      if (dist > 1e-6 && in.wait_left <= 0) {
        const double slow = last ? std::min(1.0, dist / 0.8) : 1.0;
        desired = in.desired_speed * slow * to / dist;
      }
    }
    Vec2 f = (desired - me.vel) / in.relaxation;
    const Vec2 e = me.vel.norm() > 0.05 ? Vec2(me.vel.normalized())
                                         : Vec2(std::cos(me.heading), std::sin(me.heading));
    // Other people.
    for (std::size_t j = 0; j < n; ++j) {
      if (j == i) continue;
      const Person& o = people[j];
      if ((o.pos - me.pos).squaredNorm() > p.interaction_range * p.interaction_range) continue;
      const bool same_group = me.group >= 0 && me.group == o.group;
      const double a = same_group ? 0.3 * p.a_people : p.a_people;
      f += agent_repulsion(me.pos, e, o.pos, me.radius + o.radius, a, p.b_people, p.lambda,
                           p.body_k);
      if (!same_group && !o.walking) {
        f += anticipation_force(me.pos, me.vel, o.pos, Vec2::Zero(), me.radius + o.radius,
                                p.a_anticipate, p.b_people, p.horizon);
      } else if (!same_group) {
        f += anticipation_force(me.pos, me.vel, o.pos, o.vel, me.radius + o.radius,
                                p.a_anticipate, p.b_people, p.horizon);
      }
    }
    // The robot, one more agent to avoid.
    const Robot& rb = scene_.robot;
    const Vec2 robot_vel = rb.v * Vec2(std::cos(rb.pose.phi), std::sin(rb.pose.phi));
    f += agent_repulsion(me.pos, e, robot_pos, me.radius + rb.radius, p.a_robot, p.b_robot,
                         p.lambda, p.body_k);
    f += anticipation_force(me.pos, me.vel, robot_pos, robot_vel, me.radius + rb.radius,
                            1.5 * p.a_anticipate, p.b_robot, p.horizon);
    // Walls, closed doors, objects.
    for (const auto& s : obstacles_) {
      if (segment_distance(me.pos, s.a, s.b) > kWallRange) continue;
      f += wall_repulsion(me.pos, me.radius, s, p.a_wall, p.b_wall, p.body_k);
    }
    // Moving groups hold together.
    if (me.group >= 0 && me.group < static_cast<int>(scene_.groups.size()) &&
        scene_.groups[me.group].moving) {
      Vec2 c = Vec2::Zero();
      int count = 0;
      for (std::size_t j = 0; j < n; ++j) {
        if (j != i && people[j].group == me.group) {
          c += people[j].pos;
          ++count;
        }
      }
      if (count > 0) {
        c /= count;
        const double spread = 0.45 * count + 0.35;
        const Vec2 d = c - me.pos;
        const double dn = d.norm();
        if (dn > spread) f += p.group_k * (dn - spread) * d / dn;
      }
    }
    acc[i] = f;
  }

  for (std::size_t i = 0; i < n; ++i) {
    Person& me = people[i];
    const PersonIntent& in = intents_[i];
    if (in.scripted()) continue;  // placed below
    if (in.stationary) {
      me.vel = Vec2::Zero();
      me.walking = false;
      continue;
    }
    me.vel += acc[i] * dt;
    const double vmax = p.max_speed_factor * in.desired_speed;
    const double sp = me.vel.norm();
    if (sp > vmax) me.vel *= vmax / sp;
    Vec2 next = me.pos + me.vel * dt;
    // No one walks through a wall: push back out of any segment closer than the body.
    for (const auto& s : obstacles_) {
      const Vec2 q = closest_on_segment(next, s.a, s.b);
      const Vec2 d = next - q;
      const double dist = d.norm();
      const double keep = 0.8 * me.radius;
      if (dist < keep) {
        // Crossing check: if the segment lies between old and new positions, stay put.
        const Vec2 nrm = dist > 1e-9 ? Vec2(d / dist) : Vec2((me.pos - q).normalized());
        next = q + keep * nrm;
        const double vn = me.vel.dot(nrm);
        if (vn < 0) me.vel -= vn * nrm;
      }
    }
    me.pos = next;
    const double speed = me.vel.norm();
    me.walking = speed > kWalking;
    if (speed > kWalking) {
      const double target = std::atan2(me.vel.y(), me.vel.x());
      const double diff = wrap_angle(target - me.heading);
      const double maxd = kTurnRate * dt;
      me.heading = wrap_angle(me.heading + std::clamp(diff, -maxd, maxd));
    }
  }
  place_scripted(scene_.time + dt);
  update_groups();
  scene_.time += dt;
}

bool World::present(std::size_t person) const {
  const PersonIntent& in = intents_.at(person);
  return !in.scripted() || path_covers(in.script, scene_.time);
}

// Replayed people do not react to anything: position from the track, velocity from
// the segment, heading along the velocity (kept while standing still).
void World::place_scripted(double t) {
  for (std::size_t i = 0; i < intents_.size(); ++i) {
    const PersonIntent& in = intents_[i];
    if (!in.scripted()) continue;
    Person& me = scene_.people[i];
    if (!path_covers(in.script, t)) {
      me.pos = in.absent_at;
      me.vel = Vec2::Zero();
      me.walking = false;
      continue;
    }
    me.pos = path_position(in.script, t);
    me.vel = path_velocity(in.script, t);
    const double speed = me.vel.norm();
    me.walking = speed > kWalking;
    if (me.walking) me.heading = std::atan2(me.vel.y(), me.vel.x());
  }
}

void World::update_groups() {
  for (std::size_t g = 0; g < scene_.groups.size(); ++g) {
    Group& grp = scene_.groups[g];
    Vec2 c = Vec2::Zero();
    int count = 0;
    for (const auto& person : scene_.people) {
      if (person.group == static_cast<int>(g)) {
        c += person.pos;
        ++count;
      }
    }
    if (count == 0) continue;
    c /= count;
    double r = 0;
    for (const auto& person : scene_.people) {
      if (person.group == static_cast<int>(g)) r = std::max(r, (person.pos - c).norm() + person.radius);
    }
    grp.center = c;
    grp.radius = r + 0.1;
  }
}

void World::update_queues() {
  for (auto& q : queues_) {
    q.timer += config_.dt;
    if (q.members.empty() || q.timer < q.service_time) continue;
    const int front = q.members.front();
    if ((scene_.people[front].pos - q.head).norm() > 0.5) continue;  // not served yet
    q.timer = 0;
    PersonIntent& leaving = intents_[front];
    leaving.waypoints = {q.exit};
    leaving.wait = {0.0};
    leaving.next = 0;
    leaving.wait_left = 0;
    q.members.erase(q.members.begin());
    for (std::size_t k = 0; k < q.members.size(); ++k) {
      PersonIntent& in = intents_[q.members[k]];
      in.waypoints = {q.head - q.dir * (q.spacing * static_cast<double>(k))};
      in.wait = {0.0};
      in.next = 0;
      in.wait_left = 0;
    }
  }
}

double robot_person_gap(const Robot& robot, const Person& person) {
  return (Vec2(robot.pose.x, robot.pose.y) - person.pos).norm() - robot.radius - person.radius;
}

bool segments_intersect(const Vec2& a, const Vec2& b, const Vec2& c, const Vec2& d) {
  const auto cross = [](const Vec2& u, const Vec2& v) { return u.x() * v.y() - u.y() * v.x(); };
  const Vec2 r = b - a, s = d - c;
  const double den = cross(r, s);
  if (std::abs(den) < 1e-12) return false;  // parallel: treat as not crossing
  const double t = cross(c - a, s) / den, u = cross(c - a, r) / den;
  return t >= 0 && t <= 1 && u >= 0 && u <= 1;
}

bool line_of_sight(const Vec2& from, const Vec2& to, const std::vector<Segment>& obstacles) {
  for (const auto& s : obstacles)
    if (segments_intersect(from, to, s.a, s.b)) return false;
  return true;
}

double robot_obstacle_gap(const Robot& robot, const std::vector<Segment>& obstacles) {
  const Vec2 c(robot.pose.x, robot.pose.y);
  double nearest = std::numeric_limits<double>::infinity();
  for (const auto& s : obstacles) nearest = std::min(nearest, segment_distance(c, s.a, s.b));
  return nearest - robot.radius;
}

bool robot_hits_obstacle(double obstacle_gap) { return obstacle_gap < -1e-3; }

bool robot_hits_obstacle(const Robot& robot, const std::vector<Segment>& obstacles) {
  return robot_hits_obstacle(robot_obstacle_gap(robot, obstacles));
}

}  // namespace olivia::sim
