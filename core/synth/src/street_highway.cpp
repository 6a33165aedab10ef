// Family "highway": two carriageways of 2-3 lanes with dashed lane lines, guard rails on posts, a central
// barrier or grass reservation, and beyond the rails long uniform borders (hedges, tree lines, noise walls or
// open verges). Few things stand out along the road: delineator posts every 50 m, a sign, sometimes a
// gantry, a few vehicles. The scene that slides along its axis when the depth prior is imperfect.
#include <algorithm>
#include <iterator>

#include "scene_builder.hpp"
#include "street_families.hpp"

namespace i2p::synth::detail {

namespace {

struct HighwayMaterials {
  int metal, concrete, foliage, bark, post, sign, tyre, glass;
  std::vector<int> paints;
};

// A guard rail along y from kXMin to kXMax: a W-beam at 0.45-0.75 m on posts every `post_spacing_m`.
void guard_rail(Builder& b, float y, float post_spacing_m, int metal) {
  b.box({(kXMin + kXMax) / 2, y, 0.6f}, {(kXMax - kXMin) / 2, 0.05f, 0.16f}, 0, metal);
  for (float x = kXMin + b.U(0, post_spacing_m); x < kXMax; x += post_spacing_m)
    b.box({x, y + 0.08f * (y > 0 ? 1.0f : -1.0f), 0.38f}, {0.06f, 0.06f, 0.38f}, 0, metal);
}

// What lines the road beyond the rail on one side (side = +1 left, -1 right), from y = edge outwards.
std::string border(Builder& b, float side, float edge, const HighwayMaterials& m) {
  const double kind = b.U(0, 1);
  if (kind < 0.4) {  // a continuous hedge in segments that touch
    const float setback = b.U(2, 7), height = b.U(1.8, 4.0), depth = b.U(1.5, 3.0);
    for (float x = kXMin; x < kXMax;) {
      const float len = b.U(15, 40);
      b.box({x + len / 2, edge + side * (setback + depth / 2 + b.U(-0.3, 0.3)), height / 2},
            {len / 2 + 0.2f, depth / 2, height / 2 * b.U(0.9, 1.1)}, 0, m.foliage);
      x += len;
    }
    return "hedge";
  }
  if (kind < 0.7) {  // a tree line: crowns close enough to merge
    const float setback = b.U(3, 10), spacing = b.U(3.5, 7.0);
    for (float x = kXMin + b.U(0, spacing); x < kXMax; x += spacing * b.U(0.8, 1.2))
      b.tree(x, edge + side * (setback + b.U(-1, 1)), 0, b.U(2, 4), b.U(2.0, 3.5), m.bark, m.foliage);
    return "tree line";
  }
  if (kind < 0.85) {  // a noise wall
    const float setback = b.U(1.5, 4), height = b.U(3, 5);
    b.box({(kXMin + kXMax) / 2, edge + side * (setback + 0.15f), height / 2},
          {(kXMax - kXMin) / 2, 0.15f, height / 2}, 0, m.concrete);
    return "noise wall";
  }
  for (int k = 0; k < 12; ++k)  // an open verge with a few far trees
    b.tree(b.U(kXMin, kXMax), edge + side * b.U(8, 40), 0, b.U(2, 4), b.U(1.5, 3.5), m.bark, m.foliage);
  return "open";
}

void gantry(Builder& b, float x, float yc, float half_span_m, int lanes, float lane_w, float median,
            const HighwayMaterials& m) {
  for (float side : {-1.0f, 1.0f}) b.cylinder(x, yc + side * half_span_m, 0, 7.0f, 0.25f, m.metal);
  b.box({x, yc, 6.6f}, {0.35f, half_span_m, 0.35f}, 0, m.metal);
  for (int lane = 0; lane < lanes; ++lane)  // panels over the right carriageway's lanes
    if (b.chance(0.6))
      b.box({x - 0.45f, yc - median - (static_cast<float>(lane) + 0.5f) * lane_w, 5.3f},
            {0.05f, lane_w * 0.45f, 1.0f}, 0, m.sign);
}

}  // namespace

void build_highway(Scene& scene, data::Rng& rng, SceneInfo& info) {
  Builder b(scene, rng);
  GroundLayout& g = scene.ground;
  const int lanes = b.chance(0.5) ? 2 : 3;
  const float lane_w = b.U(3.5, 3.75), median = b.U(1.0, 3.0), shoulder = b.U(2.0, 3.0);
  const int ego_lane =
      static_cast<int>(b.index(static_cast<std::uint64_t>(lanes)));  // 0 = next to the median
  const bool grass_median = b.chance(0.5);
  g.road_centre_y_m =
      median + (static_cast<float>(ego_lane) + 0.5f) * lane_w;  // the ego at y = 0 in the right carriageway
  g.road_half_width_m = median + static_cast<float>(lanes) * lane_w + shoulder;
  g.median_half_width_m = grass_median ? median - 0.5f : 0.0f;
  g.road = b.plain(b.colour(0.2f, 0.24f) * b.U(0.9, 1.2), b.U(0.18, 0.28), Pattern::kAsphalt, 0.1f);
  g.marking = b.plain({0.85f, 0.85f, 0.82f}, 0.6f, Pattern::kPlain, 0.03f);
  g.grass =
      b.plain(Eigen::Vector3f(0.2f, 0.3f, 0.1f) * b.U(0.8, 1.2), b.U(0.3, 0.45), Pattern::kGrass, 0.16f);
  // Lane lines: dashes of 3 m in 12 m or 6 m in 18 m between lanes, solid at the carriageways' edges.
  const bool short_dash = b.chance(0.5);
  const float dash = short_dash ? 3.0f : 6.0f, period = short_dash ? 12.0f : 18.0f;
  for (float side : {-1.0f, 1.0f}) {
    g.lines.push_back({side * (median + 0.2f), 0, 0, 0.1f});
    g.lines.push_back({side * (median + static_cast<float>(lanes) * lane_w), 0, 0, 0.1f});
    for (int j = 1; j < lanes; ++j)
      g.lines.push_back({side * (median + static_cast<float>(j) * lane_w), dash, period, 0.075f});
  }

  HighwayMaterials m;
  m.metal = b.plain({0.55f, 0.56f, 0.58f}, 0.5f, Pattern::kMetal, 0.02f);
  m.concrete = b.plain(Eigen::Vector3f::Constant(b.U(0.45, 0.65)), b.U(0.3, 0.45), Pattern::kConcrete, 0.05f);
  m.foliage =
      b.plain(Eigen::Vector3f(0.11f, 0.24f, 0.08f) * b.U(0.8, 1.3), b.U(0.3, 0.45), Pattern::kFoliage, 0.25f);
  m.bark = b.plain({0.25f, 0.18f, 0.12f}, 0.3f, Pattern::kBark, 0.1f);
  m.post = b.plain({0.9f, 0.9f, 0.88f}, 0.8f, Pattern::kPlain, 0.02f);  // delineators carry reflectors
  m.sign = b.plain(b.chance(0.5) ? Eigen::Vector3f(0.05f, 0.3f, 0.12f) : Eigen::Vector3f(0.08f, 0.2f, 0.6f),
                   0.9f, Pattern::kPlain, 0.01f);
  m.tyre = b.plain({0.05f, 0.05f, 0.05f}, 0.05f, Pattern::kPlain, 0.02f);
  m.glass = b.plain({0.08f, 0.1f, 0.13f}, 0.05f, Pattern::kGlass, 0.01f);
  for (int k = 0; k < 5; ++k)
    m.paints.push_back(b.plain(kCarPalette[b.index(std::size(kCarPalette))] * b.U(0.9, 1.1), b.U(0.1, 0.3),
                               Pattern::kCarPaint, 0.02f));

  const float yc = g.road_centre_y_m, w = g.road_half_width_m;
  // The central reservation: a concrete barrier, or a guard rail in the grass.
  if (grass_median)
    guard_rail(b, yc, b.U(2, 4), m.metal);
  else
    b.box({(kXMin + kXMax) / 2, yc, 0.42f}, {(kXMax - kXMin) / 2, 0.25f, 0.42f}, 0, m.concrete);
  std::string right_border;
  for (float side : {-1.0f, 1.0f}) {
    const float rail = yc + side * (w + 0.4f);
    guard_rail(b, rail, b.U(2, 4), m.metal);
    const std::string kind = border(b, side, rail, m);
    if (side < 0) right_border = kind;
    // Delineator posts every 50 m just outside the rail.
    const float phase = b.U(0, 50);
    for (float x = kXMin + phase; x < kXMax; x += 50)
      b.cylinder(x, rail + side * 0.5f, 0, 1.0f, 0.06f, m.post);
  }
  info.style = right_border;
  // A roadside sign on the right or left, sometimes a gantry over the carriageway.
  if (b.chance(0.6)) {
    const float side = b.chance(0.7) ? -1.0f : 1.0f, x = b.U(-40, 80), y = yc + side * (w + 1.5f);
    for (float dx : {-0.8f, 0.8f}) b.cylinder(x, y + dx, 0, 2.5f, 0.06f, m.metal);
    b.box({x, y, 3.2f}, {0.04f, 1.2f, 0.8f}, 0, m.sign);
  }
  if (b.chance(0.35)) {
    gantry(b, b.U(-30, 90), yc, w + 1.0f, lanes, lane_w, median, m);
    info.style += ", gantry";
  }
  // Vehicles in the lanes of either carriageway, none within 10 m of the ego vehicle in its own lane.
  const int vehicles = static_cast<int>(b.index(4));
  for (int k = 0; k < vehicles; ++k) {
    const float side = b.chance(0.65) ? -1.0f : 1.0f;
    const int lane = static_cast<int>(b.index(static_cast<std::uint64_t>(lanes)));
    const float y = yc + side * (median + (static_cast<float>(lane) + 0.5f) * lane_w), x = b.U(-50, 80);
    if (std::abs(y) < 2.0f && std::abs(x) < 10) continue;
    const int paint = m.paints[b.index(m.paints.size())];
    b.vehicle(x, y, b.U(-1, 1) * kDegToRad, b.chance(0.3), paint, m.tyre, m.glass);
  }
}

}  // namespace i2p::synth::detail
