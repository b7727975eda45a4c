// Private to olivia_sim: the scene as vertical primitives that both sensors see.
// The camera (camera.cpp) paints them column by column; the LiDAR (lidar.cpp)
// casts its beams at them. Every primitive is a vertical prism or a sphere
// standing between heights z0 and z1 above the floor.
#pragma once

#include <vector>

#include "olivia/sim/scene.hpp"

namespace olivia::sim::detail {

enum class Shape { kSegment, kCircle, kBox, kSphere };

// How the camera colours a primitive's surface (LiDAR ignores it).
enum class Material {
  kPlain,
  kWall,       // skirting board, panel joints
  kDoor,       // panel with inset edges and a handle near b
  kHead,       // face on the front (along `facing`), hair at the back and on top
  kTorso,      // collar and zip on the front face
  kWetSign,    // yellow A-frame with a black band
  kSignPanel,  // coloured panel with a white symbol
  kFoliage,    // leafy texture
  kWheel,      // dark tyre, silver hub
};

struct Prim {
  Shape shape = Shape::kSegment;
  Vec2 a{0, 0}, b{0, 0};       // segment: endpoints; circle, sphere, box: centre in a
  double r = 0;                // circle, sphere: radius
  Vec2 axis{1, 0};             // box: unit local x axis
  Vec2 half{0.1, 0.1};         // box: half extents along axis and its left normal
  double z0 = 0, z1 = 1;       // m above the floor
  Color color, color2;         // main colour; secondary (hair, handle, symbol)
  Color skin{210, 170, 140};   // heads and torsos: skin
  Material mat = Material::kPlain;
  Vec2 facing{1, 0};           // heads and torsos: the person's facing (unit)
  double light_scale = 1.0;    // extra per-primitive brightness (room seen through a door)
};

// A ray o + t d (d need not be unit) against a primitive's 2-D footprint.
struct RayHit {
  double t_near = 0, t_far = 0;  // parameters along d (entry, exit)
  Vec2 normal{0, 0};             // unit outward normal at entry
  double s = 0;                  // segment: metres from a; box: entry face coordinate in [-1, 1]
  int face = -1;                 // box: 0 +axis (front), 1 -axis, 2 +left, 3 -left
  double half_chord = 0;         // sphere: half height of the slice the ray cuts (m)
};

bool intersect(const Prim& p, const Vec2& o, const Vec2& d, RayHit& hit);

// Everything visible in the scene as primitives. `with_details` adds what only
// the camera resolves (shoes, faces, walker rails, door handles stay textures).
std::vector<Prim> build_prims(const Scene& scene, bool with_details = true);

// The ceiling height the camera draws: the tallest wall (2.5 m without walls).
double ceiling_height(const Scene& scene);

// Stable per-person appearance from the id.
Color skin_tone(int person_id);
Color hair_colour(int person_id);

}  // namespace olivia::sim::detail
