// Families "rural", "suburban" and "corridor" (the urban family is street_urban.cpp, the highway
// street_highway.cpp).
#include "street_families.hpp"

#include <algorithm>
#include <iterator>

#include "scene_builder.hpp"

namespace i2p::synth::detail {

namespace {

struct Common {
  int foliage, bark, metal, tyre, glass, post;
  std::vector<int> paints;
};

Common common_materials(Builder& b) {
  Common m;
  m.foliage =
      b.plain(Eigen::Vector3f(0.12f, 0.25f, 0.08f) * b.U(0.8, 1.3), b.U(0.3, 0.45), Pattern::kFoliage, 0.25f);
  m.bark = b.plain({0.25f, 0.18f, 0.12f}, 0.3f, Pattern::kBark, 0.1f);
  m.metal = b.plain({0.45f, 0.46f, 0.48f}, 0.45f, Pattern::kMetal, 0.02f);
  m.tyre = b.plain({0.05f, 0.05f, 0.05f}, 0.05f, Pattern::kPlain, 0.02f);
  m.glass = b.plain({0.08f, 0.1f, 0.13f}, 0.05f, Pattern::kGlass, 0.01f);
  m.post = b.plain({0.9f, 0.9f, 0.88f}, 0.8f, Pattern::kPlain, 0.02f);
  for (int k = 0; k < 5; ++k)
    m.paints.push_back(b.plain(kCarPalette[b.index(std::size(kCarPalette))] * b.U(0.9, 1.1), b.U(0.1, 0.3),
                               Pattern::kCarPaint, 0.02f));
  return m;
}

// Road, marking and grass materials and a two-lane cross-section with the ego in the right-hand lane.
void two_lane_ground(Builder& b, GroundLayout& g, double half_width_lo, double half_width_hi) {
  g.road_half_width_m = b.U(half_width_lo, half_width_hi);
  g.road_centre_y_m = b.U(0.42, 0.5) * g.road_half_width_m;
  g.road = b.plain(b.colour(0.2f, 0.24f) * b.U(0.9, 1.3), b.U(0.18, 0.28), Pattern::kAsphalt, 0.1f);
  g.marking = b.plain({0.85f, 0.85f, 0.82f}, 0.55f, Pattern::kPlain, 0.03f);
  g.grass =
      b.plain(Eigen::Vector3f(0.2f, 0.3f, 0.1f) * b.U(0.8, 1.2), b.U(0.3, 0.45), Pattern::kGrass, 0.16f);
}

// Oncoming or leading vehicles in the two lanes, none within 10 m of the ego vehicle in its lane.
void traffic(Builder& b, const GroundLayout& g, const Common& m, int most) {
  const int n = static_cast<int>(b.index(static_cast<std::uint64_t>(most + 1)));
  for (int k = 0; k < n; ++k) {
    const float lane = g.road_centre_y_m + (b.chance(0.5) ? -0.5f : 0.5f) * g.road_half_width_m;
    const float x = b.U(-50, 80);
    if (std::abs(lane) < 2.0f && std::abs(x) < 10) continue;
    b.vehicle(x, lane, b.U(-2, 2) * kDegToRad, b.chance(0.15), m.paints[b.index(m.paints.size())], m.tyre,
              m.glass);
  }
}

}  // namespace

void build_rural_road(Scene& scene, data::Rng& rng, SceneInfo& info) {
  Builder b(scene, rng);
  GroundLayout& g = scene.ground;
  two_lane_ground(b, g, 2.8, 3.5);
  if (b.chance(0.7)) g.lines.push_back({0.0f, 3.0f, b.chance(0.5) ? 9.0f : 12.0f});
  if (b.chance(0.5))
    for (float side : {-1.0f, 1.0f}) g.lines.push_back({side * (g.road_half_width_m - 0.2f)});
  if ((info.junction = g.has_junction = b.chance(0.2))) {  // a farm track across
    g.junction_x_m = b.U(15, 50);
    g.junction_half_width_m = b.U(1.5, 2.5);
  }
  const Common m = common_materials(b);
  const int field_wall = b.plain(b.colour(0.35f, 0.6f), b.U(0.25, 0.4), Pattern::kConcrete, 0.08f);
  const int house =
      b.plain(kFacadePalette[b.index(std::size(kFacadePalette))], b.U(0.2, 0.45), Pattern::kFacade, 0.06f);
  const float yc = g.road_centre_y_m, w = g.road_half_width_m;
  auto on_track = [&](float x, float margin) {
    return g.has_junction && std::abs(x - g.junction_x_m) < g.junction_half_width_m + margin;
  };
  int trees = 0;
  for (float side : {-1.0f, 1.0f}) {
    const float edge = yc + side * w;
    // Trees along the verge, irregular, with the occasional long gap.
    const float spacing = b.U(5, 14), setback = b.U(1.5, 4);
    for (float x = kXMin + b.U(0, spacing); x < kXMax; x += spacing * b.U(0.7, 1.3)) {
      if (b.chance(0.05)) x += b.U(20, 50);
      if (on_track(x, 3) || !b.chance(0.8)) continue;
      b.tree(x, edge + side * (setback + b.U(-0.5, 0.5)), 0, b.U(2, 4), b.U(1.5, 3.5), m.bark, m.foliage);
      ++trees;
    }
    // Hedge segments, a field fence on posts, delineators.
    if (b.chance(0.4))
      for (int k = 0; k < 3; ++k) {
        const float x0 = b.U(kXMin, kXMax - 40), len = b.U(10, 40), h = b.U(1.5, 2.5);
        b.box({x0 + len / 2, edge + side * (setback + 2.5f), h / 2}, {len / 2, 0.8f, h / 2}, 0, m.foliage);
      }
    if (b.chance(0.5)) {
      const float y = edge + side * b.U(6, 10);
      for (float x = kXMin; x < kXMax; x += 3)
        if (!on_track(x, 1)) b.cylinder(x, y, 0, 1.2f, 0.05f, m.bark);
      b.box({(kXMin + kXMax) / 2, y, 1.0f}, {(kXMax - kXMin) / 2, 0.015f, 0.015f}, 0, m.metal);
    } else if (b.chance(0.3)) {
      const float y = edge + side * b.U(6, 12), h = b.U(0.8, 1.5);
      b.box({(kXMin + kXMax) / 2, y, h / 2}, {(kXMax - kXMin) / 2, 0.25f, h / 2}, 0, field_wall);
    }
    if (b.chance(0.6))
      for (float x = kXMin + b.U(0, 50); x < kXMax; x += 50)
        b.cylinder(x, edge + side * 0.75f, 0, 1.0f, 0.06f, m.post);
  }
  // A farmhouse and a barn off the road.
  if (b.chance(0.5)) {
    const float side = b.chance(0.5) ? 1.0f : -1.0f, x = b.U(-60, 100), y = yc + side * (w + b.U(15, 40));
    const float len = b.U(10, 16), dep = b.U(8, 12), h = b.U(5, 8);
    b.box({x, y, h / 2}, {len / 2, dep / 2, h / 2}, b.U(-20, 20) * kDegToRad, house);
    if (b.chance(0.6))
      b.box({x + b.U(15, 25), y + side * b.U(0, 8), 3.5f}, {b.U(6, 10), b.U(4, 6), 3.5f},
            b.U(-10, 10) * kDegToRad, field_wall);
  }
  if (b.chance(0.5)) {  // a speed sign on the right
    const float x = b.U(-30, 70);
    b.cylinder(x, yc - w - 0.8f, 0, 2.2f, 0.04f, m.metal);
    b.box({x, yc - w - 0.8f, 2.5f}, {0.03f, 0.35f, 0.35f}, 0, m.post);
  }
  traffic(b, g, m, 2);
  info.style = trees > 20 ? "tree-lined" : "open";
}

void build_suburban_street(Scene& scene, data::Rng& rng, SceneInfo& info) {
  Builder b(scene, rng);
  GroundLayout& g = scene.ground;
  two_lane_ground(b, g, 3.5, 5.0);
  if (b.chance(0.5)) g.lines.push_back({0.0f, 3.0f, 9.0f});
  if ((info.junction = g.has_junction = b.chance(0.3))) {
    g.junction_x_m = b.U(15, 50);
    g.junction_half_width_m = b.U(3.5, 5);
  }
  const Common m = common_materials(b);
  const int concrete =
      b.plain(Eigen::Vector3f::Constant(b.U(0.5, 0.65)), b.U(0.3, 0.45), Pattern::kConcrete, 0.06f);
  const int fence = b.plain(b.colour(0.4f, 0.8f), b.U(0.2, 0.4), Pattern::kPlain, 0.04f);
  std::vector<int> walls;
  for (int k = 0; k < 4; ++k) {
    Material mat;
    mat.albedo = kFacadePalette[b.index(std::size(kFacadePalette))] * b.U(0.85, 1.1);
    mat.albedo2 = b.colour(0.05f, 0.15f);
    mat.reflectance = b.U(0.2, 0.5);
    mat.pattern = Pattern::kFacade;
    mat.spacing_m = b.U(2.5, 4.0);
    mat.floor_m = b.U(2.7, 3.2);
    mat.texture = 0.06f;
    walls.push_back(b.material(mat));
  }
  const float yc = g.road_centre_y_m, w = g.road_half_width_m;
  const float curb = b.U(0.1, 0.15), strip = b.chance(0.5) ? b.U(1, 2.5) : 0.0f, walk = b.U(1.5, 2.2);
  auto in_junction = [&](float x0, float x1, float margin) { return g.meets_junction(x0, x1, margin); };
  for (float side : {-1.0f, 1.0f}) {
    const float edge = yc + side * w;
    // The sidewalk behind an optional planting strip, cut at the cross street.
    const float jx0 = g.junction_x_m - g.junction_half_width_m,
                jx1 = g.junction_x_m + g.junction_half_width_m;
    const std::vector<std::pair<float, float>> spans =
        g.has_junction ? std::vector<std::pair<float, float>>{{kXMin, jx0}, {jx1, kXMax}}
                       : std::vector<std::pair<float, float>>{{kXMin, kXMax}};
    for (auto [x0, x1] : spans)
      b.box({(x0 + x1) / 2, edge + side * (strip + walk / 2), curb / 2}, {(x1 - x0) / 2, walk / 2, curb / 2},
            0, concrete);
    const float lot = edge + side * (strip + walk);
    // Detached houses set back behind front yards, with gaps (driveways, gardens).
    for (float x = kXMin + b.U(0, 10); x < kXMax;) {
      const float len = b.U(8, 14), dep = b.U(8, 12), h = b.U(5, 8), setback = b.U(5, 12);
      if (in_junction(x, x + len, 3)) {
        x = g.junction_x_m + g.junction_half_width_m + 3.01f;
        continue;
      }
      b.box({x + len / 2, lot + side * (setback + dep / 2), h / 2}, {len / 2, dep / 2, h / 2},
            b.U(-3, 3) * kDegToRad, walls[b.index(walls.size())]);
      if (b.chance(0.4))  // a garage beside it
        b.box({x + len + 3, lot + side * (setback + 3), 1.5f}, {2.5f, 3.0f, 1.5f}, 0, concrete);
      if (b.chance(0.3))  // a car in the driveway
        b.vehicle(x + len + 3, lot + side * setback * 0.5f, side * 90 * kDegToRad, false,
                  m.paints[b.index(m.paints.size())], m.tyre, m.glass);
      if (b.chance(0.5))  // bushes in the front yard
        for (int k = 0; k < 3; ++k) {
          const float r = b.U(0.5, 1.3);
          b.ellipsoid({x + b.U(0, len), lot + side * b.U(1, setback - 1), r * 0.7f}, {r, r, r * 0.8f},
                      m.foliage);
        }
      if (b.chance(0.3))  // a low fence or hedge along the lot's front
        b.box({x + len / 2, lot + side * 0.3f, 0.5f}, {len / 2 + 2, 0.05f, 0.5f}, 0,
              b.chance(0.5) ? fence : m.foliage);
      x += len + b.U(6, 20);
    }
    // Parked cars along the curb with gaps.
    const float fill = b.U(0.15, 0.5);
    for (float x = kXMin; x + 6 < kXMax; x += 6) {
      if (in_junction(x, x + 6, 3) || !b.chance(fill)) continue;
      const float y = edge - side * 1.1f;
      if (std::abs(y) < 2.0f && std::abs(x + 3) < 8) continue;
      b.vehicle(x + 3, y, b.U(-3, 3) * kDegToRad, false, m.paints[b.index(m.paints.size())], m.tyre, m.glass);
    }
    if (b.chance(0.4)) {  // street trees in the planting strip
      const float spacing = b.U(10, 20);
      for (float x = kXMin + b.U(0, spacing); x < kXMax; x += spacing)
        if (!in_junction(x - 2, x + 2, 1))
          b.tree(x, edge + side * std::max(0.6f, strip / 2), curb, b.U(2, 3), b.U(1.2, 2.5), m.bark,
                 m.foliage);
    }
    if (b.chance(0.7)) {  // street lights
      const float spacing = b.U(30, 45);
      for (float x = kXMin + b.U(0, spacing); x < kXMax; x += spacing)
        if (!in_junction(x - 1, x + 1, 1)) b.cylinder(x, edge + side * 0.4f, curb, b.U(5, 7), 0.09f, m.metal);
    }
  }
  traffic(b, g, m, 2);
  info.style = strip > 0 ? "planting strips" : "plain sidewalks";
}

void build_corridor(Scene& scene, data::Rng& rng, SceneInfo& info) {
  Builder b(scene, rng);
  GroundLayout& g = scene.ground;
  two_lane_ground(b, g, 3.5, 5.0);
  for (float side : {-1.0f, 1.0f}) g.lines.push_back({side * (g.road_half_width_m - 0.3f)});
  // One uniform material for both borders: a plain wall or a clipped hedge, the same height all along.
  const bool hedge = b.chance(0.4);
  const int border =
      hedge ? b.plain(Eigen::Vector3f(0.12f, 0.25f, 0.08f), 0.35f, Pattern::kPlain, 0.01f)
            : b.plain(Eigen::Vector3f::Constant(b.U(0.45, 0.65)), b.U(0.3, 0.45), Pattern::kPlain, 0.01f);
  const int concrete = b.plain(Eigen::Vector3f::Constant(0.55f), 0.35f, Pattern::kPlain, 0.01f);
  const float yc = g.road_centre_y_m, w = g.road_half_width_m, curb = b.U(0.1, 0.15), walk = b.U(1.5, 3.0);
  const float height = b.U(3, 8), depth = 2.0f;
  // Longer than the LiDAR's reach in both directions, so no end is seen.
  constexpr float kX0 = -170, kX1 = 170;
  for (float side : {-1.0f, 1.0f}) {
    const float edge = yc + side * w;
    b.box({0, edge + side * walk / 2, curb / 2}, {(kX1 - kX0) / 2, walk / 2, curb / 2}, 0, concrete);
    b.box({0, edge + side * (walk + depth / 2), height / 2}, {(kX1 - kX0) / 2, depth / 2, height / 2}, 0,
          border);
  }
  info.style = hedge ? "hedges" : "walls";
}

}  // namespace i2p::synth::detail
