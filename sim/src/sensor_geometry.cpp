// The scene as vertical primitives for the camera and the LiDAR (sensor_geometry.hpp).
#include "sensor_geometry.hpp"

#include <algorithm>
#include <cmath>

namespace olivia::sim::detail {
namespace {

double cross2(const Vec2& a, const Vec2& b) { return a.x() * b.y() - a.y() * b.x(); }
Vec2 left_of(const Vec2& u) { return {-u.y(), u.x()}; }
Vec2 unit_from_angle(double a) { return {std::cos(a), std::sin(a)}; }

Color scale(const Color& c, double k) {
  auto f = [k](std::uint8_t v) {
    return static_cast<std::uint8_t>(std::clamp(std::lround(v * k), 0L, 255L));
  };
  return {f(c.r), f(c.g), f(c.b)};
}

Prim box(const Vec2& centre, const Vec2& axis, double half_along, double half_across, double z0,
         double z1, Color color, Material mat = Material::kPlain) {
  Prim p;
  p.shape = Shape::kBox;
  p.a = centre;
  p.axis = axis;
  p.half = {half_along, half_across};
  p.z0 = z0;
  p.z1 = z1;
  p.color = color;
  p.mat = mat;
  return p;
}

Prim circle(const Vec2& centre, double r, double z0, double z1, Color color) {
  Prim p;
  p.shape = Shape::kCircle;
  p.a = centre;
  p.r = r;
  p.z0 = z0;
  p.z1 = z1;
  p.color = color;
  return p;
}

Prim segment(const Vec2& a, const Vec2& b, double z0, double z1, Color color, Material mat) {
  Prim p;
  p.shape = Shape::kSegment;
  p.a = a;
  p.b = b;
  p.z0 = z0;
  p.z1 = z1;
  p.color = color;
  p.mat = mat;
  return p;
}

void add_person(const Person& person, double time, bool details, std::vector<Prim>& out) {
  const Vec2 f = unit_from_angle(person.heading);
  const Vec2 l = left_of(f);
  const Vec2 c = person.pos;
  const double h = person.height > 0.3 ? person.height : 1.7;
  const double s = std::clamp(h / 1.75, 0.45, 1.3);  // body scale
  const Color skin = skin_tone(person.id), hair = hair_colour(person.id);
  const double speed = person.vel.norm();
  const double phase = (person.walking && speed > 0.15) ? std::sin(time * 5.5 * speed + person.id) : 0.0;

  auto head = [&](const Vec2& centre, double zc, double r) {
    Prim p;
    p.shape = Shape::kSphere;
    p.a = centre;
    p.r = r;
    p.z0 = zc - r;
    p.z1 = zc + r;
    p.color = skin;
    p.color2 = hair;
    p.skin = skin;
    p.mat = Material::kHead;
    p.facing = f;
    out.push_back(p);
  };
  auto torso = [&](const Vec2& centre, double z0, double z1) {
    Prim p = box(centre, f, 0.11 * s, 0.2 * s, z0, z1, person.shirt, Material::kTorso);
    p.skin = skin;
    p.facing = f;
    out.push_back(p);
  };
  const Color shoe{35, 30, 30};

  if (person.aid == MobilityAid::kWheelchair) {
    // Seated: the chair's wheels, seat and backrest; thighs forward, shins down.
    const Color frame{45, 45, 55}, metal{185, 185, 195};
    for (double side : {-1.0, 1.0}) {
      Prim w = box(c + l * (side * 0.31), f, 0.3, 0.025, 0.0, 0.62, Color{30, 30, 32}, Material::kWheel);
      w.color2 = metal;
      out.push_back(w);
      if (details) out.push_back(circle(c - f * 0.24 + l * (side * 0.22), 0.025, 0.55, 1.0, metal));
    }
    out.push_back(box(c, f, 0.22, 0.25, 0.44, 0.52, frame));
    out.push_back(box(c - f * 0.23, f, 0.03, 0.24, 0.5, 0.98, frame));
    out.push_back(box(c + f * 0.22, f, 0.17, 0.16, 0.45, 0.58, person.trousers));
    out.push_back(box(c + f * 0.4, f, 0.05, 0.15, 0.08, 0.5, person.trousers));
    out.push_back(box(c + f * 0.45, f, 0.08, 0.15, 0.0, 0.1, shoe));
    const double top = 0.52 + 0.45 * s;
    torso(c - f * 0.08, 0.52, top);
    for (double side : {-1.0, 1.0}) out.push_back(circle(c - f * 0.02 + l * (side * 0.24 * s), 0.05 * s, 0.6, top - 0.05, scale(person.shirt, 0.85)));
    head(c - f * 0.06, top + 0.13 * s, 0.11 * s);
    return;
  }

  const double leg_top = 0.47 * h;
  for (double side : {-1.0, 1.0}) {
    const Vec2 foot = c + l * (side * 0.09 * s) + f * (side * 0.13 * s * phase);
    out.push_back(circle(foot, 0.075 * s, 0.07, leg_top, person.trousers));
    if (details) out.push_back(circle(foot + f * 0.03, 0.08 * s, 0.0, 0.07, shoe));
    else out.push_back(circle(foot, 0.08 * s, 0.0, 0.07, shoe));
  }
  const double shoulder = 0.82 * h;
  torso(c, leg_top - 0.02, shoulder);
  for (double side : {-1.0, 1.0}) {
    const Vec2 hand = c + l * (side * 0.25 * s) - f * (side * 0.1 * s * phase);
    out.push_back(circle(hand, 0.05 * s, 0.5 * h, shoulder - 0.02, scale(person.shirt, 0.85)));
  }
  const double r_head = 0.11 * s;
  head(c, h - r_head, r_head);

  if (person.aid == MobilityAid::kWalker) {
    const Color metal{195, 195, 205};
    for (double side : {-1.0, 1.0}) {
      for (double fwd : {0.12, 0.45}) out.push_back(circle(c + f * fwd + l * (side * 0.27), 0.028, 0.0, 0.85, metal));
      out.push_back(box(c + f * 0.28 + l * (side * 0.27), f, 0.18, 0.025, 0.8, 0.87, metal));
    }
    out.push_back(box(c + f * 0.45, f, 0.025, 0.27, 0.5, 0.56, metal));
  } else if (person.aid == MobilityAid::kCane) {
    const Vec2 tip = c + f * 0.18 - l * 0.3;
    out.push_back(circle(tip, 0.022, 0.12, 0.5 * h, Color{240, 240, 240}));
    out.push_back(circle(tip, 0.024, 0.0, 0.12, Color{200, 30, 30}));
  }
}

void add_door(const Door& door, double wall_height, const Color& wall_color, std::vector<Prim>& out) {
  const Vec2 ab = door.b - door.a;
  const double w = ab.norm();
  if (w < 1e-6) return;
  const Vec2 u = ab / w;
  const Vec2 n = left_of(u);
  const double top = 2.1;
  const Color frame = scale(door.color, 0.7);
  // Jambs and the lintel above the gap.
  out.push_back(box(door.a, u, 0.05, 0.07, 0.0, top + 0.05, frame));
  out.push_back(box(door.b, u, 0.05, 0.07, 0.0, top + 0.05, frame));
  out.push_back(segment(door.a, door.b, top, std::max(wall_height, top + 0.1), wall_color, Material::kWall));
  Prim leaf;
  if (door.state == DoorState::kClosed) {
    leaf = segment(door.a, door.b, 0.0, top, door.color, Material::kDoor);
  } else {
    // Hinged at a, swung into the left side by 90 degrees (open) or 45 (half open).
    const double angle = door.state == DoorState::kOpen ? M_PI / 2 : M_PI / 4;
    const Vec2 dir = u * std::cos(angle) + n * std::sin(angle);
    leaf = segment(door.a + dir * 0.06, door.a + dir * (w - 0.04), 0.0, top, door.color, Material::kDoor);
  }
  leaf.color2 = Color{205, 205, 210};
  out.push_back(leaf);
}

void add_marking(const Marking& m, std::vector<Prim>& out) {
  const Vec2 f = unit_from_angle(m.yaw);
  if (m.kind == "wet_floor") {
    // The yellow A-frame stands at the marking; the wet patch is painted by the camera.
    Prim p = box(m.position, f, 0.13, 0.2, 0.0, 0.62, Color{250, 205, 20}, Material::kWetSign);
    p.color2 = Color{20, 20, 20};
    out.push_back(p);
    return;
  }
  if (m.on_floor) return;  // painted on the floor: the camera draws it per pixel
  const Color pole{120, 120, 125};
  out.push_back(circle(m.position, 0.03, 0.0, m.sign_height - 0.2, pole));
  Prim panel = box(m.position, f, 0.025, 0.25, m.sign_height - 0.22, m.sign_height + 0.22, m.color,
                   Material::kSignPanel);
  panel.color2 = Color{250, 250, 250};
  out.push_back(panel);
}

void add_object(const Object& o, std::vector<Prim>& out) {
  const Vec2 axis = unit_from_angle(o.yaw);
  if (o.kind == "plant") {
    const double pot_top = std::min(0.45, 0.4 * o.height);
    const double r = std::min(o.half_extent.x(), o.half_extent.y());
    out.push_back(box(o.center, axis, r * 0.75, r * 0.75, 0.0, pot_top, Color{165, 90, 55}));
    Prim leaves;
    leaves.shape = Shape::kCircle;
    leaves.a = o.center;
    leaves.r = r * 1.1;
    leaves.z0 = pot_top;
    leaves.z1 = o.height;
    leaves.color = o.color;
    leaves.mat = Material::kFoliage;
    out.push_back(leaves);
    return;
  }
  if (o.kind == "pillar" && std::abs(o.half_extent.x() - o.half_extent.y()) < 1e-9) {
    out.push_back(circle(o.center, o.half_extent.x(), 0.0, o.height, o.color));
    return;
  }
  out.push_back(box(o.center, axis, o.half_extent.x(), o.half_extent.y(), 0.0, o.height, o.color));
}

}  // namespace

Color skin_tone(int id) {
  static const Color tones[] = {{235, 200, 170}, {215, 170, 135}, {180, 130, 95}, {140, 95, 65}, {100, 70, 50}};
  return tones[static_cast<unsigned>(id * 7 + 3) % 5];
}

Color hair_colour(int id) {
  static const Color hair[] = {{25, 20, 18}, {70, 45, 30}, {120, 80, 45}, {200, 170, 110}, {150, 150, 150}, {45, 30, 25}};
  return hair[static_cast<unsigned>(id * 5 + 1) % 6];
}

double ceiling_height(const Scene& scene) {
  double h = 0;
  for (const auto& w : scene.walls) h = std::max(h, w.height);
  return h > 0.5 ? h : 2.5;
}

std::vector<Prim> build_prims(const Scene& scene, bool with_details) {
  std::vector<Prim> out;
  out.reserve(scene.walls.size() + 5 * scene.doors.size() + 2 * scene.objects.size() +
              14 * scene.people.size() + 2 * scene.markings.size());
  const double ceiling = ceiling_height(scene);
  for (const auto& w : scene.walls) {
    out.push_back(segment(w.a, w.b, 0.0, w.height, w.color, Material::kWall));
  }
  const Color wall_color = scene.walls.empty() ? Color{200, 200, 190} : scene.walls.front().color;
  for (const auto& d : scene.doors) add_door(d, ceiling, wall_color, out);
  for (const auto& o : scene.objects) add_object(o, out);
  for (const auto& m : scene.markings) add_marking(m, out);
  for (const auto& p : scene.people) add_person(p, scene.time, with_details, out);
  return out;
}

bool intersect(const Prim& p, const Vec2& o, const Vec2& d, RayHit& hit) {
  switch (p.shape) {
    case Shape::kSegment: {
      const Vec2 e = p.b - p.a;
      const double den = cross2(d, e);
      if (std::abs(den) < 1e-12) return false;
      const Vec2 ao = p.a - o;
      const double t = cross2(ao, e) / den;
      const double s = cross2(ao, d) / den;
      if (t <= 1e-6 || s < 0 || s > 1) return false;
      const double len = e.norm();
      Vec2 n = left_of(e) / len;
      if (n.dot(d) > 0) n = -n;
      hit.t_near = hit.t_far = t;
      hit.normal = n;
      hit.s = s * len;
      hit.face = 0;
      return true;
    }
    case Shape::kCircle:
    case Shape::kSphere: {
      const Vec2 oc = o - p.a;
      const double a = d.squaredNorm();
      const double b = 2 * d.dot(oc);
      const double c = oc.squaredNorm() - p.r * p.r;
      const double disc = b * b - 4 * a * c;
      if (disc < 0 || c < 0) return false;  // miss, or the ray starts inside
      const double sq = std::sqrt(disc);
      const double t0 = (-b - sq) / (2 * a), t1 = (-b + sq) / (2 * a);
      if (t0 <= 1e-6) return false;
      hit.t_near = t0;
      hit.t_far = t1;
      hit.normal = (oc + d * t0) / p.r;
      const double tc = -b / (2 * a);
      const double b2 = (oc + d * tc).squaredNorm();
      hit.half_chord = std::sqrt(std::max(0.0, p.r * p.r - b2));
      hit.s = 0;
      hit.face = 0;
      return true;
    }
    case Shape::kBox: {
      const Vec2 v = left_of(p.axis);
      const Vec2 oc = o - p.a;
      const double ol[2] = {oc.dot(p.axis), oc.dot(v)};
      const double dl[2] = {d.dot(p.axis), d.dot(v)};
      const double hl[2] = {p.half.x(), p.half.y()};
      double tmin = -1e30, tmax = 1e30;
      int face = -1;
      for (int k = 0; k < 2; ++k) {
        if (std::abs(dl[k]) < 1e-12) {
          if (std::abs(ol[k]) > hl[k]) return false;
          continue;
        }
        double ta = (-hl[k] - ol[k]) / dl[k], tb = (hl[k] - ol[k]) / dl[k];
        int fa = 2 * k + 1, fb = 2 * k;  // entering through -side first when dl > 0
        if (ta > tb) {
          std::swap(ta, tb);
          std::swap(fa, fb);
        }
        if (ta > tmin) {
          tmin = ta;
          face = fa;
        }
        tmax = std::min(tmax, tb);
      }
      if (tmax < tmin || tmin <= 1e-6) return false;
      hit.t_near = tmin;
      hit.t_far = tmax;
      const Vec2 axes[2] = {p.axis, v};
      hit.normal = axes[face / 2] * (face % 2 == 0 ? 1.0 : -1.0);
      const int other = 1 - face / 2;
      hit.s = (ol[other] + dl[other] * tmin) / hl[other];
      hit.face = face;
      return true;
    }
  }
  return false;
}

}  // namespace olivia::sim::detail
