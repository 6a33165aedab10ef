// Family "urban": the project's original street generator (facades, sidewalks, street trees, parked cars,
// lights, signs, a cross street), with its own styles urban / suburban / open drawn per seed.
#include <algorithm>
#include <iterator>

#include "scene_builder.hpp"
#include "street_families.hpp"

namespace i2p::synth::detail {

void build_urban_street(Scene& scene, data::Rng& rng, SceneInfo& info) {
  Builder b(scene, rng);
  const double style_draw = rng.uniform();
  info.style = style_draw < 0.45 ? "urban" : style_draw < 0.8 ? "suburban" : "open";
  info.repetitive = b.chance(0.3);
  info.low_texture = b.chance(0.2);
  const float tex = info.low_texture ? 0.015f : 0.08f;

  // Street cross-section (metres): the ego LiDAR drives in the right-hand lane, so the road's axis lies left
  // of it.
  GroundLayout& g = scene.ground;
  g.road_half_width_m = b.U(3.5, 7.0);
  g.road_centre_y_m = b.U(0.4, 0.5) * g.road_half_width_m;
  info.junction = g.has_junction = b.chance(0.35);
  g.junction_x_m = b.U(12, 45);
  g.junction_half_width_m = b.U(4, 7);
  g.road = b.plain(b.colour(0.2f, 0.24f) * b.U(0.9, 1.3), b.U(0.18, 0.28), Pattern::kAsphalt,
                   info.low_texture ? 0.02f : 0.1f);
  g.marking = b.plain({0.85f, 0.85f, 0.82f}, 0.55f, Pattern::kPlain, 0.03f);
  // A dashed centre line (3 m of every 9 m) and solid edge lines 0.35 m inside the road's edges.
  const float edge_line = g.road_half_width_m - 0.35f;
  g.lines = {{0.0f, 3.0f, 9.0f}, {edge_line}, {-edge_line}};
  g.grass =
      b.plain(Eigen::Vector3f(0.18f, 0.3f, 0.1f) * b.U(0.8, 1.2), b.U(0.3, 0.45), Pattern::kGrass, tex * 2);
  const int concrete =
      b.plain(Eigen::Vector3f::Constant(b.U(0.45, 0.6)), b.U(0.3, 0.45), Pattern::kConcrete, tex);
  const int glass = b.plain({0.08f, 0.1f, 0.13f}, 0.05f, Pattern::kGlass, 0.01f);
  const int bark = b.plain({0.25f, 0.18f, 0.12f}, 0.3f, Pattern::kBark, 0.1f);
  const int foliage =
      b.plain(Eigen::Vector3f(0.12f, 0.25f, 0.08f) * b.U(0.8, 1.3), b.U(0.3, 0.45), Pattern::kFoliage, 0.25f);
  const int metal = b.plain({0.45f, 0.46f, 0.48f}, 0.45f, Pattern::kMetal, 0.02f);
  const int sign = b.plain({0.1f, 0.25f, 0.7f}, 0.9f, Pattern::kPlain, 0.01f);  // retro-reflective
  const int tyre = b.plain({0.05f, 0.05f, 0.05f}, 0.05f, Pattern::kPlain, 0.02f);
  const int wall = b.plain(b.colour(0.35f, 0.65f), b.U(0.2, 0.4), Pattern::kConcrete, tex);
  std::vector<int> facades;
  for (int k = 0; k < (info.repetitive ? 1 : 5); ++k) {
    Material m;
    m.albedo = kFacadePalette[rng.index(std::size(kFacadePalette))] * b.U(0.85, 1.1);
    m.albedo2 = b.colour(0.05f, 0.15f);
    m.reflectance = b.U(0.2, 0.5);
    m.pattern = info.low_texture ? Pattern::kPlain : Pattern::kFacade;
    m.spacing_m = b.U(2.2, 4.0);
    m.floor_m = b.U(2.8, 3.6);
    m.texture = tex;
    facades.push_back(b.material(m));
  }
  std::vector<int> paints;
  for (int k = 0; k < 6; ++k)
    paints.push_back(b.plain(kCarPalette[rng.index(std::size(kCarPalette))] * b.U(0.9, 1.1), b.U(0.1, 0.3),
                             Pattern::kCarPaint, 0.02f));

  const float w = g.road_half_width_m, yc = g.road_centre_y_m;
  const float sidewalk = b.U(1.5, 4.0), curb = b.U(0.1, 0.18);
  const float x_min = -110, x_max = 120;
  auto in_junction = [&](float x0, float x1, float margin) { return g.meets_junction(x0, x1, margin); };
  // Pieces of [x_min, x_max] outside the junction (with a margin), for things that run along the street.
  auto along = [&](float margin) {
    std::vector<std::pair<float, float>> spans;
    if (!g.has_junction) return std::vector<std::pair<float, float>>{{x_min, x_max}};
    spans.push_back({x_min, g.junction_x_m - g.junction_half_width_m - margin});
    spans.push_back({g.junction_x_m + g.junction_half_width_m + margin, x_max});
    return spans;
  };

  const float open_side_sign = b.chance(0.5) ? 1.0f : -1.0f;
  for (float side : {-1.0f, 1.0f}) {
    const float edge = yc + side * w;  // road edge on this side
    // Sidewalk (raised by the curb height).
    for (auto [x0, x1] : along(0))
      b.box({(x0 + x1) / 2, edge + side * sidewalk / 2, curb / 2}, {(x1 - x0) / 2, sidewalk / 2, curb / 2}, 0,
            concrete);

    const bool open_side = info.style == "open" && side == open_side_sign;
    const float setback = info.style == "urban" ? b.U(0, 1.5) : b.U(2, 8);
    const float front = edge + side * (sidewalk + setback);
    // Facades, or an open field with a wall or fence.
    if (!open_side) {
      const float rep_len = b.U(10, 25), rep_h = b.U(6, 20), rep_d = b.U(8, 16);
      float x = x_min;
      while (x < x_max) {
        const float len = info.repetitive ? rep_len : b.U(8, 30);
        const float gap = info.style == "urban" ? (b.chance(0.7) ? 0.0f : b.U(1, 6)) : b.U(3, 12);
        if (in_junction(x, x + len, sidewalk + 1)) {  // skip past the cross street (always moving forward)
          x = std::max(x + 1.0f, g.junction_x_m + g.junction_half_width_m + sidewalk + 1.01f);
          continue;
        }
        const float h = info.repetitive ? rep_h : (info.style == "urban" ? b.U(8, 25) : b.U(4, 9));
        const float depth = info.repetitive ? rep_d : b.U(8, 20);
        const float jitter = info.repetitive ? 0.0f : b.U(-0.6, 0.6);
        const int mat = facades[static_cast<size_t>(rng.index(facades.size()))];
        b.box({x + len / 2, front + side * (depth / 2 + jitter), h / 2}, {len / 2, depth / 2, h / 2},
              b.U(-2, 2) * kDegToRad, mat);
        // Relief: balconies or a bay along the facade.
        if (!info.low_texture && b.chance(0.5)) {
          const float floor_h = scene.materials[static_cast<size_t>(mat)].floor_m;
          for (float z = floor_h; z < h - 1; z += floor_h)
            if (b.chance(0.6))
              b.box({x + len / 2, front - side * (0.45f - jitter), z}, {len / 2 * 0.8f, 0.45f, 0.08f}, 0,
                    concrete);
        } else if (b.chance(0.3)) {
          b.box({x + len * 0.5f, front - side * (0.5f - jitter), h * 0.4f}, {len * 0.15f, 0.5f, h * 0.4f}, 0,
                mat);
        }
        // A door at street level.
        b.box({x + len * b.U(0.2, 0.8), front - side * (0.02f - jitter), 1.1f}, {0.6f, 0.05f, 1.1f}, 0,
              glass);
        x += len + gap;
      }
      // Front yards: bushes and a low fence.
      if (setback > 2.5f) {
        for (auto [x0, x1] : along(1))
          for (float xb = x0; xb < x1; xb += b.U(4, 14))
            if (b.chance(0.5)) {
              const float r = b.U(0.5, 1.2);
              b.ellipsoid({xb, edge + side * (sidewalk + b.U(0.8, setback - 0.8)), r * 0.7f},
                          {r, r, r * 0.8f}, foliage);
            }
        if (b.chance(0.5))
          for (auto [x0, x1] : along(1))
            b.box({(x0 + x1) / 2, edge + side * (sidewalk + 0.3f), 0.5f}, {(x1 - x0) / 2, 0.04f, 0.5f}, 0,
                  wall);
      }
    } else {
      const float wall_h = b.U(1, 2.5);
      for (auto [x0, x1] : along(1))
        b.box({(x0 + x1) / 2, front, wall_h / 2}, {(x1 - x0) / 2, 0.1f, wall_h / 2}, 0, wall);
      for (int k = 0; k < 15; ++k) {  // trees in the field behind
        const float tx = b.U(x_min, x_max), ty = front + side * b.U(3, 40);
        const float th = b.U(2, 4), cr = b.U(2, 4);
        b.cylinder(tx, ty, 0, th + cr * 0.5f, 0.25f, bark);
        b.ellipsoid({tx, ty, th + cr}, {cr, cr, cr * 1.2f}, foliage);
      }
    }

    // Street trees: a row on the sidewalk (the repetitive case the paper says breaks matching).
    if (info.repetitive || b.chance(0.5)) {
      const float spacing = b.U(6, 12), th = b.U(2, 3.5), cr = b.U(1.2, 2.5);
      for (auto [x0, x1] : along(2))
        for (float xt = x0 + b.U(0, spacing); xt < x1; xt += spacing) {
          const float ty = edge + side * sidewalk * 0.6f;
          b.cylinder(xt, ty, curb, th + cr * 0.5f, b.U(0.12, 0.25), bark);
          b.ellipsoid({xt, ty, curb + th + cr}, {cr, cr, cr * b.U(1.0, 1.4)}, foliage);
        }
    }
    // Street lights and signs.
    const float light_spacing = b.U(18, 35);
    for (auto [x0, x1] : along(1))
      for (float xl = x0 + b.U(0, light_spacing); xl < x1; xl += light_spacing) {
        const float h = b.U(5, 8), y = edge + side * 0.4f;
        b.cylinder(xl, y, curb, h, 0.1f, metal);
        b.box({xl, y - side * 0.8f, curb + h}, {0.1f, 0.8f, 0.06f}, 0, metal);
      }
    for (int k = 0; k < 2; ++k)
      if (b.chance(0.6)) {
        const float xs = b.U(-40, 60), y = edge + side * 0.3f;
        if (in_junction(xs - 1, xs + 1, 1)) continue;
        b.cylinder(xs, y, curb, 2.4f, 0.04f, metal);
        b.box({xs, y, curb + 2.6f}, {0.03f, 0.35f, 0.35f}, 0, sign);
      }

    // Parked cars along this side's curb.
    const float fill = b.U(0.1, 0.8);
    for (auto [x0, x1] : along(3))
      for (float xc = x0; xc + 6 < x1; xc += 6)
        if (b.chance(fill)) {
          const float y = edge - side * 1.15f;
          if (std::abs(y) < 2.0f && std::abs(xc + 3) < 8)
            continue;  // keep the ego vehicle's surroundings free
          const int paint = paints[static_cast<size_t>(rng.index(paints.size()))];
          const float yaw = b.U(-3, 3) * kDegToRad;
          const double kind = rng.uniform();
          const float len = kind < 0.7 ? b.U(4.0, 4.8) : b.U(4.8, 5.6), wid = b.U(1.7, 1.95);
          const float body_top = kind < 0.7 ? b.U(0.95, 1.1) : b.U(1.8, 2.2);
          b.box({xc + 3, y, 0.17f}, {len / 2 * 0.85f, wid / 2 * 0.9f, 0.17f}, yaw, tyre);
          b.box({xc + 3, y, (0.32f + body_top) / 2}, {len / 2, wid / 2, (body_top - 0.32f) / 2}, yaw, paint);
          if (kind < 0.7)
            b.box({xc + 3 - 0.2f, y, body_top + 0.27f}, {len * 0.26f, wid / 2 * 0.85f, 0.27f}, yaw, glass);
        }
  }
  // Moving cars in the lanes (not on top of the ego vehicle).
  const int moving = static_cast<int>(rng.index(5));
  for (int k = 0; k < moving; ++k) {
    const float xc = b.U(-60, 80), lane = yc + (b.chance(0.5) ? -1.0f : 1.0f) * w * 0.5f;
    if (std::abs(xc) < 7 && std::abs(lane) < 2.5f) continue;
    const int paint = paints[static_cast<size_t>(rng.index(paints.size()))];
    b.vehicle(xc, lane, 0, false, paint, tyre, glass);
  }
}

}  // namespace i2p::synth::detail
