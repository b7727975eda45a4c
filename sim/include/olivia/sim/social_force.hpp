// The social force model (Helbing & Molnar 1995, with the circular exponential
// repulsion and anisotropy of Helbing, Farkas & Vicsek 2000), as free functions.
//
//   dv/dt = (v0 e - v) / tau                       goal-driving force
//         + sum_j A exp((r_ij - d_ij) / B) w(phi) n_ij + k (r_ij - d_ij)+ n_ij   people
//         + sum_W A_w exp((r_i - d_iW) / B_w) n_iW  + k (r_i - d_iW)+ n_iW       walls, objects
//         + robot term (the robot is one more agent, avoided with its own A, B)
//         + group cohesion (moving groups): k_g (c - x) when farther than the group's spread
// with w(phi) = lambda + (1 - lambda) (1 + cos phi) / 2, phi the angle between the
// person's heading and the direction to the other (people care more about what is ahead).
#pragma once

#include <vector>

#include "olivia/sim/scene.hpp"

namespace olivia::sim {

struct SocialForceParams {
  double a_people = 2.1;       // m/s^2, repulsion strength between people
  double b_people = 0.30;      // m, repulsion range
  double lambda = 0.35;        // anisotropy: weight of what is behind
  double a_wall = 3.0;         // m/s^2
  double b_wall = 0.12;        // m
  double a_robot = 3.0;        // people give the robot more room than each other
  double b_robot = 0.45;
  double body_k = 150.0;       // 1/s^2, contact (body compression) per metre of overlap
  double group_k = 1.2;        // 1/s^2, cohesion of moving groups
  double max_speed_factor = 1.3;  // |v| <= factor * desired speed
  double interaction_range = 6.0; // m, people farther than this are ignored
  double a_anticipate = 1.2;   // m/s^2, strength of the anticipation term
  double horizon = 2.5;        // s, anticipation horizon
};

// Closest point to p on segment [a, b].
Vec2 closest_on_segment(const Vec2& p, const Vec2& a, const Vec2& b);
// Distance from p to segment [a, b].
double segment_distance(const Vec2& p, const Vec2& a, const Vec2& b);
// Closest point to p on an oriented box (Object) outline; inside returns p itself.
Vec2 closest_on_box(const Vec2& p, const Object& o);
// Signed distance from p to an Object's footprint (negative inside).
double box_distance(const Vec2& p, const Object& o);

// The static obstacles as segments: walls, closed and half-open doors (half-open:
// the 40% of the gap on the hinge side, a), and the four sides of every object.
struct Segment {
  Vec2 a, b;
};
std::vector<Segment> obstacle_segments(const Scene& scene);
// Smallest distance from p to any obstacle segment (infinity when there are none).
double obstacle_distance(const Vec2& p, const std::vector<Segment>& segments);

// Repulsion on an agent at `pos` with heading direction `e` (unit) from another at
// `other` with combined radius r_sum, strength a, range b, anisotropy lambda.
Vec2 agent_repulsion(const Vec2& pos, const Vec2& e, const Vec2& other, double r_sum, double a,
                     double b, double lambda, double body_k);
// Anticipation (the velocity-dependent part of Helbing & Molnar's elliptical
// potential, in time-to-closest-approach form): repulsion from where the other will
// be at the closest approach within `horizon` seconds, plus a small sidestep to the
// walker's right when the two approach head-on (people keep right).
Vec2 anticipation_force(const Vec2& pos, const Vec2& vel, const Vec2& other, const Vec2& other_vel,
                        double r_sum, double a, double b, double horizon);
// Repulsion from the nearest point of one segment.
Vec2 wall_repulsion(const Vec2& pos, double radius, const Segment& s, double a, double b,
                    double body_k);

}  // namespace olivia::sim
