#include "olivia/sim/baselines.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>

#include "olivia/sim/rng.hpp"
#include "olivia/sim/route.hpp"

namespace olivia::sim {

namespace {

constexpr double kAssumedRadius = 0.3;  // sensor-based planners do not know a body's size

// A local goal: the route point `ahead` metres past the robot's projection.
Vec2 local_goal(const World& world, double ahead) {
  const auto& route = world.info().route;
  const Vec2 p(world.scene().robot.pose.x, world.scene().robot.pose.y);
  const RouteProjection pr = project_on_route(route, p);
  return route_point(route, pr.s + ahead);
}

// People the robot's sensors can see: in range and not behind a wall.
std::vector<const Person*> visible_people(const World& world, double range = 12.0) {
  std::vector<const Person*> out;
  const Vec2 r(world.scene().robot.pose.x, world.scene().robot.pose.y);
  for (const auto& p : world.scene().people) {
    if ((p.pos - r).norm() > range) continue;
    if (!line_of_sight(r, p.pos, world.obstacles())) continue;
    out.push_back(&p);
  }
  return out;
}

Trajectory to_robot_frame(const Pose2& origin, const std::vector<Pose2>& world_poses) {
  Trajectory t{};
  for (std::size_t i = 1; i < t.size() && i < world_poses.size(); ++i) {
    const Vec2 l = world_to_robot(origin, Vec2(world_poses[i].x, world_poses[i].y));
    t[i] = {l.x(), l.y(), wrap_angle(world_poses[i].phi - origin.phi)};
  }
  return t;
}

// ---- expert and straight ------------------------------------------------------

class ExpertPlanner : public Planner {
 public:
  explicit ExpertPlanner(ExpertConfig cfg) : cfg_(cfg) {}
  std::string name() const override { return cfg_.use_visual_cues ? "expert" : "expert_blind"; }
  double rate_hz() const override { return 5.0; }
  void reset() override { have_ = false; }
  PlannerOutput plan(const World& world) override {
    prev_ = expert_plan(world, cfg_, have_ ? &prev_ : nullptr);
    have_ = true;
    PlannerOutput out;
    out.trajectory = prev_.trajectory;
    out.dt = cfg_.dt;
    out.action = prev_.action;
    return out;
  }

 private:
  ExpertConfig cfg_;
  ExpertPlan prev_;
  bool have_ = false;
};

class StraightPlanner : public Planner {
 public:
  std::string name() const override { return "straight"; }
  double rate_hz() const override { return 5.0; }
  PlannerOutput plan(const World& world) override {
    PlannerOutput out;
    out.trajectory = route_trajectory(world, 0.0, 1.0);
    return out;
  }
};

// ---- DWA baselines ------------------------------------------------------------

double action_cost(Action a, const Trajectory& t, double dt) {
  double len = 0;
  for (std::size_t i = 1; i < t.size(); ++i) len += std::hypot(t[i].x - t[i - 1].x, t[i].y - t[i - 1].y);
  const double v = len / (dt * static_cast<double>(t.size() - 1));
  const Pose2& f = t.back();
  switch (a) {
    case Action::kVeerLeft: return std::max(0.0, 0.5 - f.y);
    case Action::kVeerRight: return std::max(0.0, 0.5 + f.y);
    case Action::kSlowDown:
    case Action::kFollow: return 2.0 * std::max(0.0, v - 0.5);
    case Action::kStopAndYield: return 3.0 * v;
    case Action::kTurnLeft: return std::max(0.0, 0.8 - f.phi);
    case Action::kTurnRight: return std::max(0.0, 0.8 + f.phi);
    case Action::kContinueStraight: return 0.5 * std::abs(f.y) + std::max(0.0, 0.8 - v);
  }
  return 0;
}

// dwa_social: obstacles (walls and people where the LiDAR sees them now) every
// call at 5 Hz; the social term (the oracle action and the people as they were)
// refreshed only at 0.6 Hz, like a VLM queried in the loop.
class DwaSocialPlanner : public Planner {
 public:
  std::string name() const override { return "dwa_social"; }
  double rate_hz() const override { return 5.0; }
  void reset() override { next_refresh_ = -1; }
  PlannerOutput plan(const World& world) override {
    const double t = world.time();
    if (next_refresh_ < 0 || t >= next_refresh_ - 1e-9) {
      action_ = expert_plan(world).action;
      snapshot_.clear();
      for (const Person* p : visible_people(world)) snapshot_.push_back(p->pos);
      next_refresh_ = (next_refresh_ < 0 ? t : next_refresh_) + 1.0 / 0.6;
    }
    std::vector<Vec2> seen;
    for (const Person* p : visible_people(world)) seen.push_back(p->pos);
    for (const auto& s : snapshot_) seen.push_back(s);
    const Action a = action_;
    const double dt = cfg_.dt;
    return dwa_plan(world, cfg_, [&seen](int) { return seen; },
                    [a, dt](const Trajectory& tr) { return 2.0 * action_cost(a, tr, dt); });
  }

 private:
  DwaConfig cfg_;
  double next_refresh_ = -1;
  Action action_ = Action::kContinueStraight;
  std::vector<Vec2> snapshot_;
};

// cv_dwa: people tracked from noisy detections, constant-velocity prediction, DWA at 5 Hz.
class CvDwaPlanner : public Planner {
 public:
  std::string name() const override { return "cv_dwa"; }
  double rate_hz() const override { return 5.0; }
  void reset() override {
    tracks_.clear();
    rng_.reset();
  }
  PlannerOutput plan(const World& world) override {
    if (!rng_) rng_ = std::make_unique<Rng>("cv_dwa", world.scene().seed);
    const double t = world.time();
    std::vector<Track> next;
    for (const Person* p : visible_people(world)) {
      const Vec2 z = p->pos + Vec2(rng_->normal(0, 0.08), rng_->normal(0, 0.08));
      Track tr{p->id, z, Vec2::Zero(), t};
      for (const auto& old : tracks_) {
        if (old.id != p->id) continue;
        const double dt = std::max(1e-3, t - old.time);
        tr.vel = 0.5 * old.vel + 0.5 * (z - old.pos) / dt;
      }
      next.push_back(tr);
    }
    tracks_ = next;
    const double dt = cfg_.dt;
    const auto& tracks = tracks_;
    return dwa_plan(world, cfg_, [&tracks, dt](int step) {
      std::vector<Vec2> out;
      for (const auto& tr : tracks) out.push_back(tr.pos + tr.vel * (dt * step));
      return out;
    });
  }

 private:
  struct Track {
    int id;
    Vec2 pos, vel;
    double time;
  };
  DwaConfig cfg_;
  std::vector<Track> tracks_;
  std::unique_ptr<Rng> rng_;
};

// ---- social-force robot -------------------------------------------------------

class SocialForcePlanner : public Planner {
 public:
  std::string name() const override { return "social_force"; }
  double rate_hz() const override { return 5.0; }
  PlannerOutput plan(const World& world) override {
    const Scene& scene = world.scene();
    const auto people = visible_people(world);
    const double fine = 0.1;
    const int per = 4;
    std::vector<Pose2> poses;
    Pose2 pose = scene.robot.pose;
    Vec2 pos(pose.x, pose.y);
    Vec2 vel = scene.robot.v * Vec2(std::cos(pose.phi), std::sin(pose.phi));
    poses.push_back(pose);
    const auto& route = world.info().route;
    const SocialForceParams sf;
    for (int k = 1; k <= per * 10; ++k) {
      const RouteProjection pr = project_on_route(route, pos);
      const Vec2 g = route_point(route, pr.s + 2.0);
      const Vec2 to = g - pos;
      const double dist = to.norm();
      const double v0 = std::min(1.0, std::sqrt(2.0 * std::max(0.0, dist - 0.05)));
      const Vec2 desired = dist > 1e-6 ? Vec2(v0 * to / dist) : Vec2::Zero();
      Vec2 f = (desired - vel) / 0.5;
      const Vec2 e = vel.norm() > 0.05 ? Vec2(vel.normalized()) : Vec2(std::cos(pose.phi), std::sin(pose.phi));
      for (const Person* p : people) {
        const Vec2 q = p->pos + p->vel * (fine * k);
        f += agent_repulsion(pos, e, q, scene.robot.radius + kAssumedRadius, 4.0, 0.4, sf.lambda, sf.body_k);
      }
      for (const auto& s : world.obstacles()) {
        if (segment_distance(pos, s.a, s.b) < 2.0)
          f += wall_repulsion(pos, scene.robot.radius, s, sf.a_wall, sf.b_wall, sf.body_k);
      }
      vel += f * fine;
      if (vel.norm() > 1.0) vel = vel.normalized();
      pos += vel * fine;
      if (vel.norm() > 0.05) pose.phi = std::atan2(vel.y(), vel.x());
      pose.x = pos.x();
      pose.y = pos.y();
      if (k % per == 0) poses.push_back(pose);
    }
    PlannerOutput out;
    out.trajectory = to_robot_frame(scene.robot.pose, poses);
    return out;
  }
};

}  // namespace

PlannerOutput dwa_plan(const World& world, const DwaConfig& cfg, const PeoplePredictor& predict,
                       const std::function<double(const Trajectory&)>& extra_cost) {
  const Scene& scene = world.scene();
  const double rr = scene.robot.radius;
  const int poses = 10;
  const int sub = 2;  // collision checks at dt / sub
  const double h = cfg.dt / sub;
  const Vec2 goal = local_goal(world, 3.0);
  std::vector<std::vector<Vec2>> people(poses + 1);
  for (int i = 0; i <= poses; ++i) people[i] = predict(i);
  double best = std::numeric_limits<double>::infinity();
  PlannerOutput out;
  out.dt = cfg.dt;
  for (int iv = 0; iv < cfg.v_samples; ++iv) {
    const double v = cfg.v_max * iv / (cfg.v_samples - 1);
    for (int iw = 0; iw < cfg.omega_samples; ++iw) {
      const double w = -cfg.omega_max + 2 * cfg.omega_max * iw / (cfg.omega_samples - 1);
      Pose2 pose = scene.robot.pose;
      std::vector<Pose2> track{pose};
      bool blocked = false, rejected = false;
      double cost = 0;
      for (int k = 1; k <= poses * sub; ++k) {
        if (!blocked) {
          Pose2 next = pose;
          const double mid = pose.phi + 0.5 * w * h;
          next.x += v * h * std::cos(mid);
          next.y += v * h * std::sin(mid);
          next.phi = wrap_angle(pose.phi + w * h);
          const double clear = obstacle_distance(Vec2(next.x, next.y), world.obstacles()) - rr;
          if (clear < 0.05) {
            blocked = true;  // the arc ends at the obstacle
            if (k <= sub * 4) rejected = true;
          } else {
            pose = next;
            cost += cfg.w_obstacle * 0.05 * std::max(0.0, 0.4 - clear) / 0.4;
          }
        }
        if (k % sub == 0) {
          const int i = k / sub;
          track.push_back(pose);
          const Vec2 p(pose.x, pose.y);
          for (const auto& q : people[i]) {
            const double gap = (p - q).norm() - rr - kAssumedRadius;
            if (gap < 0.05 && i <= 5) rejected = true;
            if (gap < cfg.social_gap) cost += cfg.w_social * (cfg.social_gap - gap) / cfg.social_gap;
          }
        }
      }
      if (rejected) continue;
      const Trajectory t = to_robot_frame(scene.robot.pose, track);
      const Vec2 end(track.back().x, track.back().y);
      cost += cfg.w_goal * (end - goal).norm() + cfg.w_speed * (cfg.v_max - v);
      if (extra_cost) cost += extra_cost(t);
      if (cost < best) {
        best = cost;
        out.trajectory = t;
      }
    }
  }
  return out;  // all rejected: stand still (a zero trajectory)
}

void register_builtin_planners() {
  static std::once_flag once;
  std::call_once(once, [] {
    register_planner("expert", [](const PlannerOptions&) {
      return std::make_unique<ExpertPlanner>(ExpertConfig{});
    });
    register_planner("expert_blind", [](const PlannerOptions&) {
      ExpertConfig c;
      c.use_visual_cues = false;
      return std::make_unique<ExpertPlanner>(c);
    });
    register_planner("straight", [](const PlannerOptions&) { return std::make_unique<StraightPlanner>(); });
    register_planner("dwa_social", [](const PlannerOptions&) { return std::make_unique<DwaSocialPlanner>(); });
    register_planner("cv_dwa", [](const PlannerOptions&) { return std::make_unique<CvDwaPlanner>(); });
    register_planner("social_force", [](const PlannerOptions&) { return std::make_unique<SocialForcePlanner>(); });
  });
}

}  // namespace olivia::sim
