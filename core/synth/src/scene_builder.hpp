// Shared by the street families' builders: one seeded stream of choices, helpers that append materials and
// primitives to a Scene. Internal to i2p_synth.
#pragma once

#include <Eigen/Core>
#include <cmath>

#include "i2p/data/random.hpp"
#include "i2p/synth/generator.hpp"

namespace i2p::synth::detail {

constexpr float kDegToRad = static_cast<float>(M_PI / 180.0);
// Along-road extent of the families built after the urban one (m): beyond the protocol's perturbation and the
// LiDAR's range.
constexpr float kXMin = -130, kXMax = 140;

// Everyday colours (linear RGB): plaster, brick, sandstone, concrete, painted walls; and common car paints.
inline const Eigen::Vector3f kFacadePalette[] = {
    {0.75f, 0.72f, 0.65f}, {0.55f, 0.3f, 0.22f}, {0.85f, 0.84f, 0.8f}, {0.5f, 0.5f, 0.5f},
    {0.7f, 0.6f, 0.45f},   {0.55f, 0.6f, 0.62f}, {0.8f, 0.7f, 0.55f},  {0.4f, 0.36f, 0.33f}};
inline const Eigen::Vector3f kCarPalette[] = {
    {0.85f, 0.85f, 0.85f}, {0.04f, 0.04f, 0.045f}, {0.6f, 0.6f, 0.62f},  {0.3f, 0.3f, 0.32f},
    {0.55f, 0.06f, 0.05f}, {0.08f, 0.14f, 0.4f},   {0.1f, 0.25f, 0.15f}, {0.7f, 0.65f, 0.55f}};

class Builder {
 public:
  Builder(Scene& scene, data::Rng& rng) : s_(scene), rng_(rng) {}

  float U(double a, double b) { return static_cast<float>(rng_.uniform(a, b)); }
  bool chance(double p) { return rng_.uniform() < p; }

  int material(Material m) {
    s_.materials.push_back(m);
    return static_cast<int>(s_.materials.size() - 1);
  }
  int plain(Eigen::Vector3f albedo, float reflectance, Pattern pattern, float texture) {
    Material m;
    m.albedo = albedo;
    m.reflectance = reflectance;
    m.pattern = pattern;
    m.texture = texture;
    return material(m);
  }
  void box(Eigen::Vector3f centre, Eigen::Vector3f half, float yaw, int mat) {
    Primitive p;
    p.kind = Primitive::Kind::kBox;
    p.center = centre;
    p.half = half;
    p.cos_yaw = std::cos(yaw);
    p.sin_yaw = std::sin(yaw);
    p.material = mat;
    s_.primitives.push_back(p);
  }
  void cylinder(float x, float y, float z0, float height, float radius, int mat) {
    Primitive p;
    p.kind = Primitive::Kind::kCylinder;
    p.center = {x, y, z0 + height / 2};
    p.half = {radius, radius, height / 2};
    p.material = mat;
    s_.primitives.push_back(p);
  }
  void ellipsoid(Eigen::Vector3f centre, Eigen::Vector3f radii, int mat) {
    Primitive p;
    p.kind = Primitive::Kind::kEllipsoid;
    p.center = centre;
    p.half = radii;
    p.material = mat;
    s_.primitives.push_back(p);
  }
  Eigen::Vector3f colour(float lo, float hi) { return {U(lo, hi), U(lo, hi), U(lo, hi)}; }
  std::uint64_t index(std::uint64_t n) { return rng_.index(n); }

  // A tree standing at (x, y, z0): a trunk to the crown's centre and an ellipsoid crown of radius crown_m.
  void tree(float x, float y, float z0, float trunk_m, float crown_m, int bark, int foliage) {
    cylinder(x, y, z0, trunk_m + crown_m * 0.5f, U(0.12, 0.3), bark);
    ellipsoid({x, y, z0 + trunk_m + crown_m}, {crown_m, crown_m, crown_m * U(1.0, 1.4)}, foliage);
  }
  // A vehicle centred at (x, y) heading along yaw: tyres, body and (cars) a glass cabin; a truck is a box.
  void vehicle(float x, float y, float yaw, bool truck, int paint, int tyre, int glass) {
    if (truck) {
      const float len = U(10, 16), wid = U(2.4, 2.55), top = U(3.4, 4.0);
      box({x, y, 0.25f}, {len / 2 * 0.9f, wid / 2 * 0.9f, 0.25f}, yaw, tyre);
      box({x, y, (0.5f + top) / 2}, {len / 2, wid / 2, (top - 0.5f) / 2}, yaw, paint);
      return;
    }
    const float len = U(4.0, 4.8), wid = U(1.7, 1.9), top = U(0.95, 1.1);
    box({x, y, 0.17f}, {len / 2 * 0.85f, wid / 2 * 0.9f, 0.17f}, yaw, tyre);
    box({x, y, (0.32f + top) / 2}, {len / 2, wid / 2, (top - 0.32f) / 2}, yaw, paint);
    box({x - 0.2f * std::cos(yaw), y - 0.2f * std::sin(yaw), top + 0.27f},
        {len * 0.26f, wid / 2 * 0.85f, 0.27f}, yaw, glass);
  }

 private:
  Scene& s_;
  data::Rng& rng_;
};

}  // namespace i2p::synth::detail
