// The teacher's caption writer (teacher.hpp). A caption is built from blocks:
// S (the social scenario), P (the people and groups in view), E (objects, doors,
// signs, light), A (the action with a reason) and C (a caution), put in a seeded
// order, each sentence drawn from several templates with synonyms. Descriptions
// use only words that no action phrase contains (no "straight", "turn", "slow",
// "stop", "wait" as a word, "follow", "behind", "move", "go"), so the one action
// phrase in A is what action_from_caption() finds.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "olivia/sim/teacher.hpp"
#include "teacher_lexicon.hpp"

namespace olivia::sim {
namespace {

using detail::colour_name;
using detail::pick;

std::string cap(std::string s) {
  if (!s.empty()) s[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(s[0])));
  return s;
}

std::string with_article(const std::string& word_phrase) {
  const char c = word_phrase.empty() ? 'x' : static_cast<char>(std::tolower(static_cast<unsigned char>(word_phrase[0])));
  return (std::string("aeiou").find(c) != std::string::npos ? "an " : "a ") + word_phrase;
}

std::string join(const std::vector<std::string>& items, Rng& rng) {
  if (items.empty()) return "";
  if (items.size() == 1) return items[0];
  std::string out;
  const bool oxford = rng.bernoulli(0.3);
  for (std::size_t i = 0; i < items.size(); ++i) {
    if (i > 0) out += (i + 1 == items.size()) ? (oxford && items.size() > 2 ? ", and " : " and ") : ", ";
    out += items[i];
  }
  return out;
}

std::string number_word(int n, Rng& rng) {
  static const char* words[] = {"zero", "one", "two", "three", "four", "five", "six", "seven", "eight"};
  if (n >= 0 && n <= 8 && rng.bernoulli(0.7)) return words[n];
  return std::to_string(n);
}

std::string metres(double d, Rng& rng) {
  char buf[32];
  const double r = d < 4 ? std::round(d * 2) / 2 : std::round(d);
  if (std::abs(r - std::round(r)) < 1e-9) std::snprintf(buf, sizeof buf, "%d", static_cast<int>(std::lround(r)));
  else std::snprintf(buf, sizeof buf, "%.1f", r);
  const std::string unit = pick(rng, {" metres", " meters", " m", " metres"});
  return std::string(buf) + (r == 1.0 && unit != " m" ? unit.substr(0, unit.size() - 1) : unit);
}

// Where something is, seen from the robot (robot frame: x forward, y left).
std::string position_phrase(const Vec2& rel, Rng& rng) {
  const double b = std::atan2(rel.y(), rel.x()) * 180 / M_PI;
  const double a = std::abs(b);
  const std::string side = b > 0 ? "left" : "right";
  if (a < 7) return pick(rng, {"directly ahead", "dead ahead", "right in front of the robot", "in the centre of the view",
                               "in front of the robot", "ahead in the middle of the path"});
  if (a < 22) {
    const int i = rng.uniform_int(0, 3);
    if (i == 0) return "ahead and slightly to the " + side;
    if (i == 1) return "a little to the " + side + " of centre";
    if (i == 2) return "just " + side + " of the path ahead";
    return "ahead, slightly " + side;
  }
  if (a < 55) {
    const int i = rng.uniform_int(0, 4);
    if (i == 0) return "on the " + side;
    if (i == 1) return "to the " + side;
    if (i == 2) return "on the robot's " + side;
    if (i == 3) return "off to the " + side;
    return "on the " + side + "-hand side";
  }
  const int i = rng.uniform_int(0, 2);
  if (i == 0) return "far to the " + side;
  if (i == 1) return "at the " + side + " edge of the view";
  return "well over to the " + side;
}

std::string distance_phrase(double d, Rng& rng) {
  const int i = rng.uniform_int(0, 5);
  if (i <= 2) {
    const std::string m = metres(d, rng);
    if (i == 0) return "about " + m + " away";
    if (i == 1) return "roughly " + m + " from the robot";
    return "some " + m + " off";
  }
  if (d < 1.6) return pick(rng, {"very close", "in the immediate vicinity", "within a couple of steps", "close enough to touch"});
  if (d < 3.5) return pick(rng, {"close by", "nearby", "a short distance away", "a few steps away"});
  if (d < 7) return pick(rng, {"a few metres away", "at a moderate distance", "several metres off"});
  return pick(rng, {"in the distance", "some way off", "far down the path", "well away from the robot"});
}

struct PersonWords {
  std::string np;   // indefinite: "a child in a yellow top"
  std::string ref;  // definite: "the child in yellow"
  std::string tag;  // for the short caption: "child in yellow"
};

PersonWords describe_person(const Person& p, Rng& rng) {
  PersonWords w;
  const std::string top = colour_name(p.shirt, rng);
  const std::string bottom = colour_name(p.trousers, rng);
  const std::string garment = pick(rng, {"shirt", "jacket", "top", "sweater", "hoodie", "T-shirt", "coat"});
  const std::string legs = pick(rng, {"trousers", "pants", "jeans", "slacks"});
  std::string base, core;
  if (p.aid == MobilityAid::kWheelchair) {
    base = pick(rng, {"a wheelchair user", "a person in a wheelchair", "someone in a wheelchair", "a person using a wheelchair"});
    core = "wheelchair user";
  } else if (p.aid == MobilityAid::kWalker) {
    base = pick(rng, {"an older person with a walker", "a person using a walking frame", "someone pushing a walker", "an elderly pedestrian with a walker"});
    core = "person with the walker";
  } else if (p.aid == MobilityAid::kCane) {
    base = pick(rng, {"a person with a cane", "someone walking with a cane", "a pedestrian using a white cane", "a person carrying a white cane"});
    core = "person with the cane";
  } else if (p.child) {
    base = pick(rng, {"a child", "a young child", "a small child", "a kid", "a little child"});
    core = "child";
  } else {
    base = pick(rng, {"a person", "a pedestrian", "someone", "an adult", "a passer-by", "an individual", "a person"});
    core = pick(rng, {"person", "pedestrian"});
  }
  const bool aid = p.aid != MobilityAid::kNone;
  const int form = rng.uniform_int(0, 4);
  switch (form) {
    case 0: w.np = base + " in " + with_article(top + " " + garment); break;
    case 1: w.np = base + " wearing " + with_article(top + " " + garment); break;
    case 2: w.np = base + " in " + with_article(top + " " + garment) + " and " + bottom + " " + legs; break;
    case 3: w.np = base + " dressed in " + top; break;
    default: w.np = aid ? base + ", in " + top : base + " in " + top + " and " + bottom; break;
  }
  w.ref = rng.bernoulli(0.5) ? "the " + core + " in " + top : "the " + core + " in the " + top + " " + garment;
  if (aid && rng.bernoulli(0.5)) w.ref = "the " + core;
  w.tag = core + " in " + top;
  return w;
}

// A walking or standing person's motion relative to the robot.
std::string motion_phrase(const Vec2& rel_vel, bool standing, bool in_group, Rng& rng) {
  const double v = rel_vel.norm();
  if (standing || v < 0.15) {
    if (in_group) return pick(rng, {"standing and chatting", "talking together", "standing in conversation", "gathered in a chat"});
    return pick(rng, {"standing still", "standing", "stationary", "standing in place", "not walking"});
  }
  const std::string pace = v < 0.7 ? pick(rng, {" at a gentle pace", " unhurriedly", " at a leisurely pace", ""})
                                   : (v > 1.3 ? pick(rng, {" briskly", " quickly", " at a fast pace", ""}) : std::string());
  const std::string walk = in_group ? "walking together" : pick(rng, {"walking", "strolling", "heading"});
  if (rel_vel.x() < -0.55 * v)
    return pick(rng, {walk + " towards the robot", "approaching", "coming towards the robot", walk + " in the robot's direction",
                      "heading this way"}) + pace;
  if (rel_vel.x() > 0.55 * v)
    return pick(rng, {walk + " away from the robot", walk + " in the same direction as the robot", "moving away", walk + " the same way"}) + pace;
  const std::string dir = rel_vel.y() > 0 ? "left" : "right";
  const std::string from = rel_vel.y() > 0 ? "right" : "left";
  return pick(rng, {"crossing from " + from + " to " + dir, walk + " across the path towards the " + dir,
                    "cutting across to the " + dir, "crossing the path to the " + dir}) + pace;
}

std::string facing_phrase(double rel_heading, Rng& rng) {
  const double c = std::cos(rel_heading), s = std::sin(rel_heading);
  if (c < -0.7) return pick(rng, {"facing the robot", "looking towards the camera", "facing this way", "with their face towards us"});
  if (c > 0.7) return pick(rng, {"with their back to the robot", "facing away", "turned away from the camera", "seen from behind"});
  const std::string side = s > 0 ? "left" : "right";
  return pick(rng, {"facing " + side, "seen in profile, facing " + side, "looking to the " + side});
}

struct Seen {
  Vec2 rel{0, 0}, rel_vel{0, 0};
  double dist = 0;
  std::vector<const Person*> members;
  bool group = false, moving = false, vulnerable = false;
  double facing_rel = 0;  // the first member's heading relative to the robot's
  PersonWords words;
};

std::string scenario_phrase(const std::string& family, Rng& rng, bool short_form) {
  struct Entry { const char* family; std::vector<std::string> lng, shrt; };
  static const std::vector<Entry> table = {
      {"narrow_hallway", {"narrow hallway", "tight corridor", "narrow corridor", "slim passageway"}, {"narrow hallway", "tight corridor", "narrow corridor"}},
      {"blind_corner", {"corridor that bends at a blind corner", "blind corner", "corner where the view ahead is hidden", "hallway with a blind corner"}, {"blind corner", "hidden corner"}},
      {"static_groups_dynamic_people", {"open area with standing groups and people walking past", "lobby where groups chat while others walk by", "hall with conversation groups and passers-by"}, {"lobby with standing groups", "hall with chatting groups"}},
      {"dynamic_groups_dynamic_people", {"busy concourse with groups walking together", "walkway with moving groups and single walkers", "crowded passage where groups walk side by side"}, {"busy concourse", "walkway with moving groups"}},
      {"doorway", {"doorway", "passage through a door", "entrance with a door", "door between two spaces"}, {"doorway", "door passage"}},
      {"crossing_flow", {"junction where people cross the robot's path", "intersection with cross traffic", "crossing where pedestrians walk across"}, {"busy junction", "crossing flow"}},
      {"against_traffic", {"corridor with a stream of people coming the other way", "hallway with oncoming foot traffic", "passage against the flow of pedestrians"}, {"oncoming foot traffic", "counter-flow corridor"}},
      {"overtaking", {"hallway with people walking ahead in the same direction", "corridor where the robot catches up with pedestrians", "passage shared with walkers heading the same way"}, {"same-direction walkers", "corridor with walkers ahead"}},
      {"wet_floor_hallway", {"hallway with a wet floor", "corridor with a wet patch on the floor", "passage where the floor is wet"}, {"wet-floor hallway", "corridor with a wet patch"}},
      {"queue", {"area where people stand in a queue", "queue of people lining up", "waiting line at a counter"}, {"queue area", "waiting line"}},
      {"yield_to_vulnerable", {"corridor shared with a vulnerable pedestrian", "hallway where a person with reduced mobility is passing", "passage with a vulnerable road user"}, {"vulnerable pedestrian", "reduced-mobility encounter"}},
  };
  for (const auto& e : table)
    if (family == e.family) return short_form ? pick(rng, e.shrt) : pick(rng, e.lng);
  std::string name = family;
  std::replace(name.begin(), name.end(), '_', ' ');
  return short_form ? name : name + " scene";
}

std::string light_adjective(double light, Rng& rng) {
  if (light < 0.8) return pick(rng, {"dimly lit", "poorly lit", "gloomy", "dark"});
  if (light > 1.15) return pick(rng, {"brightly lit", "well lit", "bright", "sunny"});
  return "";
}

struct Thing {
  std::string np;  // "a closed door"
  Vec2 rel{0, 0};
  double dist = 0;
  bool sign = false;
};

std::string thing_noun(const Object& o, Rng& rng) {
  std::string noun;
  if (o.kind == "bench") noun = pick(rng, {"bench", "wooden bench", "seat"});
  else if (o.kind == "plant") noun = pick(rng, {"potted plant", "plant", "planter"});
  else if (o.kind == "bin") noun = pick(rng, {"bin", "waste bin", "rubbish bin", "trash can"});
  else if (o.kind == "pillar") noun = pick(rng, {"pillar", "column"});
  else if (o.kind == "desk") noun = pick(rng, {"desk", "table"});
  else if (o.kind == "cart") noun = pick(rng, {"cart", "trolley"});
  else if (o.kind == "counter") noun = pick(rng, {"counter", "service counter"});
  else noun = o.kind.empty() ? "box" : o.kind;
  if (rng.bernoulli(0.5)) noun = colour_name(o.color, rng) + " " + noun;
  return with_article(noun);
}

std::string marking_noun(const Marking& m, Rng& rng) {
  if (m.kind == "keep_right")
    return pick(rng, {"a blue keep-right sign", "a sign telling people to keep right", "a keep-right sign on the wall",
                      "a sign with a keep-right arrow"});
  if (m.kind == "wet_floor")
    return pick(rng, {"a yellow wet-floor sign", "a yellow caution sign for a wet floor", "a wet floor warning sign",
                      "a yellow sign warning of a wet floor"});
  if (m.kind == "slow_zone") return pick(rng, {"an orange slow-zone marking on the floor", "a slow-zone band painted on the floor"});
  if (m.kind == "queue_here") return pick(rng, {"a green queue-here marking on the floor", "a painted queue box on the floor"});
  if (m.kind == "arrow") return pick(rng, {"an arrow painted on the floor", "a floor arrow"});
  std::string k = m.kind;
  std::replace(k.begin(), k.end(), '_', ' ');
  return with_article(k + " marking");
}

std::string door_noun(const Door& d, Rng& rng) {
  if (d.state == DoorState::kClosed) return pick(rng, {"a closed door", "a shut door", "a door that is closed"});
  if (d.state == DoorState::kOpen) return pick(rng, {"an open door", "an open doorway", "a door standing open"});
  return pick(rng, {"a half-open door", "a door left ajar", "a partly open door"});
}

struct Facts {
  std::string family;
  std::vector<Seen> seen;
  std::vector<Thing> things;
  std::string light;
  int key_index = -1;            // the person the action is mostly about
  const Seen* key() const { return key_index >= 0 ? &seen[static_cast<std::size_t>(key_index)] : nullptr; }
  bool wet_left = false, wet_right = false, sign = false, static_group = false;
  std::string obstacle;          // "the bench" when one is ahead
};

Facts gather(const Scene& scene, const TeacherConfig& cfg, Rng& rng) {
  Facts f;
  f.family = scene.scenario;
  const Pose2& rp = scene.robot.pose;
  auto rel_of = [&](const Vec2& w) { return world_to_robot(rp, w); };
  auto rel_vel = [&](const Vec2& v) {
    const double c = std::cos(rp.phi), s = std::sin(rp.phi);
    return Vec2{c * v.x() + s * v.y(), -s * v.x() + c * v.y()};
  };
  std::vector<bool> used(scene.people.size(), false);
  for (std::size_t i = 0; i < scene.people.size(); ++i) {
    const Person& p = scene.people[i];
    if (used[i] || !in_camera_view(scene, p.pos, cfg.camera, cfg.describe_range)) continue;
    Seen s;
    s.members.push_back(&p);
    used[i] = true;
    if (p.group >= 0) {
      for (std::size_t j = i + 1; j < scene.people.size(); ++j) {
        const Person& q = scene.people[j];
        if (!used[j] && q.group == p.group && in_camera_view(scene, q.pos, cfg.camera, cfg.describe_range)) {
          s.members.push_back(&q);
          used[j] = true;
        }
      }
    }
    Vec2 c{0, 0}, v{0, 0};
    for (const Person* m : s.members) {
      c += m->pos;
      v += m->vel;
      s.vulnerable |= m->vulnerable();
    }
    c /= static_cast<double>(s.members.size());
    v /= static_cast<double>(s.members.size());
    s.group = s.members.size() > 1;
    s.rel = rel_of(c);
    s.rel_vel = rel_vel(v);
    s.dist = s.rel.norm();
    s.moving = v.norm() > 0.15;
    s.facing_rel = p.heading - rp.phi;
    f.static_group |= s.group && !s.moving;
    f.seen.push_back(s);
  }
  std::sort(f.seen.begin(), f.seen.end(), [](const Seen& a, const Seen& b) { return a.dist < b.dist; });
  if (f.seen.size() > static_cast<std::size_t>(cfg.max_people)) f.seen.resize(cfg.max_people);
  for (auto& s : f.seen) {
    s.words = describe_person(*s.members.front(), rng);
    if (s.group) {
      std::vector<std::string> colours;
      for (const Person* m : s.members) {
        std::string c = colour_name(m->shirt, rng);
        if (std::find(colours.begin(), colours.end(), c) == colours.end()) colours.push_back(c);
      }
      const std::string n = number_word(static_cast<int>(s.members.size()), rng);
      s.words.np = pick(rng, {"a group of " + n + " people", "a cluster of " + n + " people", "a small group of " + n}) +
                   pick(rng, {" dressed in ", " wearing ", " in "}) + join(colours, rng);
      s.words.ref = pick(rng, {"the group", "the group of " + n, "the " + n + " people"});
      s.words.tag = pick(rng, {"group of " + n, n + " people"});
    }
  }
  for (std::size_t i = 0; i < f.seen.size() && f.key_index < 0; ++i)
    if (f.seen[i].vulnerable && f.seen[i].dist < 7) f.key_index = static_cast<int>(i);
  for (std::size_t i = 0; i < f.seen.size() && f.key_index < 0; ++i)
    if (f.seen[i].rel.x() > 0) f.key_index = static_cast<int>(i);

  auto add_thing = [&](const Vec2& w, std::string np, bool sign) {
    if (!in_camera_view(scene, w, cfg.camera, cfg.describe_range)) return;
    Thing t;
    t.np = std::move(np);
    t.rel = rel_of(w);
    t.dist = t.rel.norm();
    t.sign = sign;
    f.things.push_back(t);
  };
  for (const auto& m : scene.markings) {
    const Vec2 rel = rel_of(m.position);
    if (m.kind == "wet_floor" && rel.x() > 0 && rel.x() < 8) (rel.y() > 0 ? f.wet_left : f.wet_right) = true;
    if (m.kind == "keep_right" && in_camera_view(scene, m.position, cfg.camera, cfg.describe_range)) f.sign = true;
    add_thing(m.position, marking_noun(m, rng), true);
  }
  for (const auto& d : scene.doors) add_thing(0.5 * (d.a + d.b), door_noun(d, rng), false);
  for (const auto& o : scene.objects) {
    add_thing(o.center, thing_noun(o, rng), false);
    const Vec2 rel = rel_of(o.center);
    if (f.obstacle.empty() && rel.x() > 0.5 && rel.x() < 5 && std::abs(rel.y()) < 1.2) f.obstacle = "the " + o.kind;
  }
  // Signs first (they carry the most meaning), then the nearest things.
  std::stable_sort(f.things.begin(), f.things.end(), [](const Thing& a, const Thing& b) {
    if (a.sign != b.sign) return a.sign;
    return a.dist < b.dist;
  });
  if (f.things.size() > static_cast<std::size_t>(cfg.max_things)) f.things.resize(cfg.max_things);
  f.light = light_adjective(scene.light, rng);
  return f;
}

std::string person_sentence(const Seen& s, Rng& rng) {
  const std::string np = s.words.np;
  const std::string m = motion_phrase(s.rel_vel, !s.moving, s.group, rng);
  const std::string pos = position_phrase(s.rel, rng);
  const std::string d = distance_phrase(s.dist, rng);
  const std::string is = s.group && np.rfind("a ", 0) != 0 ? " are " : " is ";
  std::string out;
  switch (rng.uniform_int(0, 11)) {
    case 0: out = cap(np) + is + m + " " + pos + ", " + d; break;
    case 1: out = cap(pos) + ", " + np + is + m; break;
    case 2: out = "There is " + np + " " + pos + ", " + m; break;
    case 3: out = cap(d) + " " + pos + " there is " + np + " who is " + m; break;
    case 4: out = "I can see " + np + " " + m + " " + pos; break;
    case 5: out = cap(np) + ", " + m + ", is " + pos + " " + d; break;
    case 6: out = "You can spot " + np + " " + pos + " " + d + ", " + m; break;
    case 7: out = cap(np) + " " + pos + is + m; break;
    case 8: out = "Notice " + np + " " + m + " " + pos; break;
    case 9: out = cap(pos) + " is " + np + ", " + m + " " + d; break;
    case 10: out = "The camera shows " + np + " " + pos + ", " + m; break;
    default: out = cap(np) + " can be seen " + pos + ", " + m; break;
  }
  if (!s.group && rng.bernoulli(s.moving ? 0.3 : 0.6)) out += ", " + facing_phrase(s.facing_rel, rng);
  return out + ".";
}

std::string group_sentence(const Seen& s, Rng& rng) {
  const std::string m = s.moving ? pick(rng, {"walking together", "walking side by side", "moving along as a group"})
                                 : pick(rng, {"standing together in conversation", "chatting in a circle", "talking in a huddle",
                                              "gathered in a chat"});
  const std::string pos = position_phrase(s.rel, rng);
  const std::string d = distance_phrase(s.dist, rng);
  switch (rng.uniform_int(0, 4)) {
    case 0: return cap(s.words.np) + " is " + m + " " + pos + ", " + d + ".";
    case 1: return cap(pos) + ", " + s.words.np + " is " + m + ".";
    case 2: return "There is " + s.words.np + " " + pos + ", " + m + ".";
    case 3: return cap(d) + " " + pos + ", " + s.words.np + " is " + m + ".";
    default: return "The robot sees " + s.words.np + " " + m + " " + pos + ".";
  }
}

std::string scenario_sentence(const Facts& f, Rng& rng) {
  std::string sc = scenario_phrase(f.family, rng, false);
  if (!f.light.empty() && rng.bernoulli(0.5)) sc = f.light + " " + sc;
  sc = with_article(sc);
  const std::string ving = pick(rng, {"navigating", "moving through", "travelling along", "driving through",
                                      "making its way through", "passing through"});
  switch (rng.uniform_int(0, 19)) {
    case 15: return "Ahead of the robot lies " + sc + ".";
    case 16: return "The picture captures " + sc + ".";
    case 17: return "We are looking at " + sc + ".";
    case 18: return "This frame was taken in " + sc + ".";
    case 19: return "The robot's camera shows " + sc + ".";
    case 0: return "The scene shows " + sc + ".";
    case 1: return "In this image the robot is " + ving + " " + sc + ".";
    case 2: return "The robot is " + ving + " " + sc + ".";
    case 3: return "This is " + sc + ".";
    case 4: return "Here the scenario is " + sc + ".";
    case 5: return "In the provided image, the scenario involves " + ving + " " + sc + ".";
    case 6: return "The social scenario is " + sc + ".";
    case 7: return "The view is of " + sc + ".";
    case 8: return "The robot finds itself in " + sc + ".";
    case 9: return "Currently the robot is " + ving + " " + sc + ".";
    case 10: return "From the robot's viewpoint, this is " + sc + ".";
    case 11: return "Scenario: " + sc + ".";
    case 12: return "The camera looks out on " + sc + ".";
    case 13: return "What we see is " + sc + ".";
    default: return "The setting is " + sc + ".";
  }
}

std::vector<std::string> people_block(const Facts& f, Rng& rng) {
  std::vector<std::string> out;
  if (f.seen.empty()) {
    out.push_back(pick(rng, {"No people are visible.", "There is nobody in view.", "Nobody is in sight right now.",
                             "The way ahead is empty of people.", "No pedestrians can be seen."}));
    return out;
  }
  int people = 0;
  for (const auto& s : f.seen) people += static_cast<int>(s.members.size());
  if (people > 1 && rng.bernoulli(0.35)) {
    const std::string n = number_word(people, rng);
    out.push_back(pick(rng, {"There are " + n + " people in view.", cap(n) + " people are visible.",
                             "The image contains " + n + " people.", "In total " + n + " people can be seen."}));
  }
  for (const auto& s : f.seen) out.push_back(s.group ? group_sentence(s, rng) : person_sentence(s, rng));
  return out;
}

std::vector<std::string> environment_block(const Facts& f, Rng& rng) {
  std::vector<std::string> out;
  std::vector<std::string> items;
  for (const auto& t : f.things) {
    const int form = rng.uniform_int(0, 2);
    if (form == 0) items.push_back(t.np + " " + position_phrase(t.rel, rng));
    else if (form == 1) items.push_back(t.np + " " + position_phrase(t.rel, rng) + ", " + distance_phrase(t.dist, rng));
    else items.push_back(t.np + " " + distance_phrase(t.dist, rng) + " " + position_phrase(t.rel, rng));
  }
  if (!items.empty()) {
    const std::string list = join(items, rng);
    const std::string be = items.size() > 1 ? "are " : "is ";
    switch (rng.uniform_int(0, 6)) {
      case 0: out.push_back("There " + be + list + "."); break;
      case 1: out.push_back("Also visible: " + list + "."); break;
      case 2: out.push_back("Along the way there " + be + list + "."); break;
      case 3: out.push_back("In view " + be + list + "."); break;
      case 4: out.push_back("The surroundings include " + list + "."); break;
      case 5: out.push_back("Other things in the frame: " + list + "."); break;
      default: out.push_back("The robot can also see " + list + "."); break;
    }
  }
  if (!f.light.empty() && rng.bernoulli(0.6)) {
    out.push_back(pick(rng, {"The area is " + f.light + ".", "Lighting: " + f.light + ".", "It is " + f.light + " here.",
                             "The space looks " + f.light + "."}));
  }
  return out;
}

std::string reason_for(Action a, const Facts& f, Rng& rng) {
  const std::string ref = f.key() ? f.key()->words.ref : "";
  const bool approaching = f.key() && f.key()->moving && f.key()->rel_vel.x() < 0;
  std::vector<std::string> r;
  switch (a) {
    case Action::kContinueStraight:
      if (f.seen.empty()) r = {"as the way ahead is clear", "since nothing blocks the path", "because the path is open", ""};
      else if (!ref.empty()) r = {"while keeping a comfortable distance from " + ref, "as there is enough room to pass " + ref,
                                  "since " + ref + " is not in the way", "at a steady pace"};
      else r = {"at a steady pace", "as there is enough room", ""};
      break;
    case Action::kVeerRight:
      if (f.sign) r.push_back("as the keep-right sign asks");
      if (!ref.empty()) r.insert(r.end(), {"to give " + ref + " room to pass", "to leave space for " + ref});
      if (approaching) r.push_back("so that " + ref + " can pass on the robot's left");
      if (f.static_group) r.push_back("to pass around the group rather than through it");
      if (f.wet_left) r.push_back("to avoid the wet patch on the floor");
      if (r.empty()) r = {"to stay on the right-hand side of the hallway", "to leave more space on the left", ""};
      break;
    case Action::kVeerLeft:
      if (!ref.empty()) r.insert(r.end(), {"to pass " + ref + " with a safe margin", "to give " + ref + " more space"});
      if (f.static_group) r.push_back("to keep clear of the group");
      if (f.wet_right) r.push_back("to avoid the wet area on the floor");
      if (!f.obstacle.empty()) r.push_back("to get around " + f.obstacle);
      if (r.empty()) r = {"to keep a safe margin from the right wall", "to make room", ""};
      break;
    case Action::kSlowDown:
      if (!ref.empty()) r.insert(r.end(), {"because " + ref + " is close", "to pass " + ref + " carefully", "as " + ref + " is nearby"});
      if (f.family == "blind_corner") r.insert(r.end(), {"because the view around the corner is hidden", "since people may appear around the corner"});
      if (f.wet_left || f.wet_right) r.push_back("because the floor is wet");
      if (f.family == "crossing_flow") r.push_back("as people are crossing ahead");
      if (r.empty()) r = {"to keep the situation safe", "to stay cautious", ""};
      break;
    case Action::kStopAndYield:
      if (!ref.empty()) r.insert(r.end(), {"to let " + ref + " pass first", "to give " + ref + " the right of way", "until " + ref + " has passed"});
      if (f.family == "doorway") r.push_back("until the doorway is clear");
      if (f.family == "crossing_flow") r.push_back("until the people crossing have passed");
      if (f.family == "queue") r.push_back("to respect the queue");
      if (r.empty()) r = {"until the path clears", "for a moment", ""};
      break;
    case Action::kTurnLeft:
    case Action::kTurnRight:
      r = {"at the corner", "to round the corner", "where the hallway bends", "to stay on the route to the goal", ""};
      break;
    case Action::kFollow:
      r = {"until there is room to pass", "as passing would be too tight", "at a respectful distance", "keeping a comfortable gap"};
      break;
  }
  return pick(rng, r);
}

// The verb phrase that states the action, with the leader for `follow`.
std::string action_phrase(Action a, const Facts& f, Rng& rng) {
  const auto& lex = detail::action_lexicon(a);
  std::string x = lex.phrases[static_cast<std::size_t>(rng.uniform_int(0, static_cast<int>(lex.writer_count) - 1))];
  if (a == Action::kFollow) x += " " + (f.key() ? f.key()->words.ref : pick(rng, {"the people ahead", "the pedestrian ahead"}));
  return x;
}

std::string action_sentence(Action a, const Facts& f, Rng& rng) {
  const std::string x = action_phrase(a, f, rng);
  const std::string r = reason_for(a, f, rng);
  const std::string xr = r.empty() ? x : x + " " + r;
  if (!r.empty() && rng.bernoulli(0.2)) {
    return cap(r) + ", " + pick(rng, {"the robot should ", "it is best to ", "the robot will ", "you should "}) + x + ".";
  }
  switch (rng.uniform_int(0, 13)) {
    case 0: return "The robot should " + xr + ".";
    case 1: return "To navigate safely, the robot should " + xr + ".";
    case 2: return "The socially appropriate action is to " + xr + ".";
    case 3: return "The best move is to " + xr + ".";
    case 4: return "It is advisable to " + xr + ".";
    case 5: return "The robot needs to " + xr + ".";
    case 6: return "Recommended action: " + xr + ".";
    case 7: return "You should " + xr + ".";
    case 8: return cap(xr) + ".";
    case 9: return "Given this, the robot will " + xr + ".";
    case 10: return "The safest plan is to " + xr + ".";
    case 11: return "Navigation-wise, the robot ought to " + xr + ".";
    case 12: return "For a socially compliant path, " + xr + ".";
    default: return "So the correct thing to do is " + xr + ".";
  }
}

std::string caution_sentence(const Facts& f, Rng& rng) {
  if (f.family == "blind_corner" && rng.bernoulli(0.5)) return pick(rng, {"Watch for people appearing around the corner.", "Someone could step out from around the corner."});
  if ((f.wet_left || f.wet_right) && rng.bernoulli(0.5)) return pick(rng, {"Beware of the wet floor.", "Keep the wheels off the wet patch."});
  if (!f.key()) return "";
  const std::string ref = f.key()->words.ref;
  return pick(rng, {"Keep a safe distance from " + ref + ".", "Avoid sudden movements near " + ref + ".",
                    "Be careful around " + ref + ".", "Give " + ref + " plenty of space.", "Stay alert to " + ref + "."});
}

std::size_t word_count(const std::string& s) {
  std::size_t n = 0;
  bool in_word = false;
  for (char c : s) {
    const bool space = std::isspace(static_cast<unsigned char>(c)) != 0;
    if (!space && !in_word) ++n;
    in_word = !space;
  }
  return n;
}

std::string short_people(const Facts& f, Rng& rng, std::size_t max_people) {
  if (f.seen.empty()) return pick(rng, {"no people in view", "nobody around", "empty path"});
  std::vector<std::string> parts;
  for (std::size_t i = 0; i < f.seen.size() && i < max_people; ++i) {
    const Seen& s = f.seen[i];
    const double b = std::atan2(s.rel.y(), s.rel.x()) * 180 / M_PI;
    const std::string side = std::abs(b) < 15 ? pick(rng, {"ahead", "in front"}) : (b > 0 ? pick(rng, {"on the left", "left"}) : pick(rng, {"on the right", "right"}));
    std::string m;
    if (!s.moving) m = s.group ? pick(rng, {"chatting", "standing"}) : pick(rng, {"standing", "still"});
    else if (s.rel_vel.x() < -0.55 * s.rel_vel.norm()) m = pick(rng, {"approaching", "oncoming"});
    else if (s.rel_vel.x() > 0.55 * s.rel_vel.norm()) m = pick(rng, {"walking away", "heading the same way"});
    else m = "crossing";
    parts.push_back(s.group || rng.bernoulli(0.5) ? s.words.tag + " " + m + " " + side : m + " " + s.words.tag + " " + side);
  }
  return join(parts, rng);
}

std::string short_caption(Action a, const Facts& f, Rng& rng, std::size_t max_people) {
  const std::string sc = scenario_phrase(f.family, rng, true);
  const std::string people = max_people > 0 ? short_people(f, rng, max_people) : pick(rng, {"people around", "others nearby"});
  const std::string x = action_phrase(a, f, rng);
  switch (rng.uniform_int(0, 5)) {
    case 0: return cap(people) + " in " + with_article(sc) + ". " + cap(x) + ".";
    case 1: return cap(sc) + ": " + people + ". Robot should " + x + ".";
    case 2: return cap(x) + "; " + people + ", " + sc + ".";
    case 3: return cap(people) + ", " + sc + (f.light.empty() ? "" : ", " + f.light) + ". Best to " + x + ".";
    case 4: return "Robot in " + with_article(sc) + " with " + people + "; it should " + x + ".";
    default: return cap(sc) + " with " + people + ". Action: " + x + ".";
  }
}

}  // namespace

Captions make_captions(const Scene& scene, Action action, std::uint64_t seed, const TeacherConfig& config) {
  Rng rng(mix64(seed ^ 0x7ea0c4e5u));
  TeacherConfig cfg = config;
  for (int attempt = 0; attempt < 6; ++attempt) {
    const Facts f = gather(scene, cfg, rng);
    std::vector<std::string> s_block{scenario_sentence(f, rng)};
    std::vector<std::string> p_block = people_block(f, rng);
    std::vector<std::string> e_block = environment_block(f, rng);
    std::string a = action_sentence(action, f, rng);
    std::string c = attempt == 0 && rng.bernoulli(0.45) ? caution_sentence(f, rng) : "";
    // Block order: mostly scenario/people/environment then the action, sometimes the action first.
    std::vector<std::vector<std::string>*> order;
    std::vector<std::string> a_block{a}, c_block;
    if (!c.empty()) c_block.push_back(c);
    switch (rng.uniform_int(0, 7)) {
      case 0: order = {&s_block, &p_block, &e_block, &a_block, &c_block}; break;
      case 1: order = {&s_block, &e_block, &p_block, &a_block, &c_block}; break;
      case 2: order = {&p_block, &s_block, &e_block, &a_block, &c_block}; break;
      case 3: order = {&e_block, &s_block, &p_block, &a_block, &c_block}; break;
      case 4: order = {&s_block, &p_block, &a_block, &e_block, &c_block}; break;
      case 5: order = {&a_block, &s_block, &p_block, &e_block, &c_block}; break;
      case 6: order = {&p_block, &e_block, &a_block, &s_block, &c_block}; break;
      default: order = {&s_block, &p_block, &e_block, &c_block, &a_block}; break;
    }
    Captions out;
    for (const auto* b : order)
      for (const auto& sentence : *b) out.long_text += (out.long_text.empty() ? "" : " ") + sentence;
    auto short_fits = [&] {
      return estimate_clip_tokens(out.short_text) <= cfg.max_short_tokens && word_count(out.short_text) <= cfg.max_short_words;
    };
    for (std::size_t people = 2;; --people) {
      out.short_text = short_caption(action, f, rng, people);
      if (short_fits() || people == 0) break;
    }
    if (estimate_clip_tokens(out.long_text) <= cfg.max_long_tokens && word_count(out.long_text) <= cfg.max_long_words &&
        short_fits())
      return out;
    // Too long: drop the caution (above), then describe fewer people, then fewer things.
    if (attempt >= 1) cfg.max_people = std::max(1, cfg.max_people - 1);
    if (attempt >= 3) cfg.max_things = std::max(0, cfg.max_things - 1);
  }
  // Last resort: scenario and action only.
  Facts f = gather(scene, cfg, rng);
  f.seen.clear();
  f.things.clear();
  f.key_index = -1;
  return {scenario_sentence(f, rng) + " " + action_sentence(action, f, rng), short_caption(action, f, rng, 0)};
}

}  // namespace olivia::sim
