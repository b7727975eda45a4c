// The closed-loop harness: a planner re-plans at its own rate, a unicycle/PID
// follower tracks its trajectory within the robot's limits, the world steps, and
// the metrics are recorded (open-loop MSE/Hausdorff against the expert's plan at
// the same state, closed-loop PSV, success, ...). Replayed people outside their
// recording (World::present) count for neither collisions nor PSV; a world with a
// reference path (the replay families) also gets ADE/FDE against it.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "olivia/sim/expert.hpp"
#include "olivia/sim/metrics.hpp"
#include "olivia/sim/world.hpp"

namespace olivia::sim {

// What a planner returns: an 11-pose robot-frame trajectory at `dt`, optionally
// its own (v, omega) command (used instead of the follower when present).
struct PlannerOutput {
  Trajectory trajectory{};
  double dt = 0.4;
  std::optional<double> v, omega;
  std::optional<Action> action;
};

// A planner. It is given the world: oracle planners may read the ground-truth
// scene and intentions; a learned-model adapter renders its sensors from
// world.scene() itself.
class Planner {
 public:
  virtual ~Planner() = default;
  virtual std::string name() const = 0;
  virtual double rate_hz() const = 0;  // how often the harness calls plan()
  virtual void reset() {}              // at the start of an episode
  virtual PlannerOutput plan(const World& world) = 0;
};

// Name -> factory. Built-in planners register in baselines.cpp
// (register_builtin_planners); other code (e.g. the model adapter: "model",
// options {"model": DIR}) registers its own with register_planner.
using PlannerOptions = std::map<std::string, std::string>;
using PlannerFactory = std::function<std::unique_ptr<Planner>(const PlannerOptions&)>;
void register_planner(const std::string& name, PlannerFactory factory);
// Throws SimError(kInvalidArgument) for an unknown name (listing the known ones).
std::unique_ptr<Planner> make_planner(const std::string& name, const PlannerOptions& options = {});
std::vector<std::string> planner_names();

// Robot limits and follower gains (Jackal-like defaults).
struct FollowerConfig {
  double v_max = 1.0;       // m/s
  double v_min = -0.2;      // m/s (a little reverse allowed)
  double omega_max = 1.5;   // rad/s
  double a_max = 1.0;       // m/s^2
  double alpha_max = 3.0;   // rad/s^2
  double lookahead = 0.6;   // m, pure-pursuit style carrot distance
  double k_heading = 2.0;   // omega per radian of heading error to the carrot
};

struct Command {
  double v = 0, omega = 0;
};

// The follower: given the trajectory in the frame of the pose where it was
// planned, how long ago it was planned, and the robot now, returns (v, omega)
// within the limits (accelerations applied against robot.v / robot.omega over dt).
// A free function so that the model's controller can share it.
Command follow_trajectory(const Trajectory& plan, double plan_dt, const Pose2& plan_origin,
                          double age, const Robot& robot, double dt, const FollowerConfig& cfg);
// Clamps a desired command to the limits given the current one.
Command limit_command(const Command& desired, const Robot& robot, double dt,
                      const FollowerConfig& cfg);
// Integrates a unicycle for dt.
Robot integrate_unicycle(const Robot& robot, const Command& cmd, double dt);

struct HarnessConfig {
  FollowerConfig follower;
  ExpertConfig expert;          // the reference for MSE/Hausdorff
  bool compare_with_expert = true;
  bool stop_on_collision = true;
};

// Called after every world step (for renderers and data writers).
using StepObserver = std::function<void(const World& world, const PlannerOutput& last_plan)>;

// Runs one episode of (family, seed) with `planner`.
EpisodeMetrics run_episode(const std::string& family, unsigned long long seed, Planner& planner,
                           const HarnessConfig& config = {}, const StepObserver& observer = {});
// Runs an episode on a world already built.
EpisodeMetrics run_episode(World world, Planner& planner, const HarnessConfig& config = {},
                           const StepObserver& observer = {});

}  // namespace olivia::sim
