// Procedural street scenes with exact geometry, for training, tests, benchmarks and load generation.
// World frame: x forward along the street, y left, z up, origin on the road surface below the LiDAR.
// A scene is a set of primitives (yawed boxes, vertical cylinders, ellipsoids) over a ground plane whose
// material depends on (x, y) (road, lane markings, grass); rays are cast through a 2D uniform grid.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace i2p::synth {

enum class Pattern : std::uint8_t {
  kPlain,
  kFacade,
  kAsphalt,
  kConcrete,
  kGrass,
  kFoliage,
  kCarPaint,
  kGlass,
  kBark,
  kMetal
};

struct Material {
  Eigen::Vector3f albedo{0.5f, 0.5f, 0.5f};    // linear RGB in [0, 1]
  Eigen::Vector3f albedo2{0.1f, 0.1f, 0.12f};  // secondary colour (windows of a facade, ...)
  float reflectance = 0.3f;                    // LiDAR reflectance in [0, 1], KITTI-like
  Pattern pattern = Pattern::kPlain;
  float spacing_m = 3.0f;  // facade: window spacing along the wall
  float floor_m = 3.0f;    // facade: storey height
  float texture = 0.08f;   // strength of the value-noise texture
};

struct Primitive {
  enum class Kind : std::uint8_t { kBox, kCylinder, kEllipsoid };
  Kind kind = Kind::kBox;
  Eigen::Vector3f center = Eigen::Vector3f::Zero();
  // Box: half extents (local axes); cylinder: (r, r, half height); ellipsoid: radii.
  Eigen::Vector3f half = Eigen::Vector3f::Ones();
  float cos_yaw = 1, sin_yaw = 0;  // box only: local x axis = (cos, sin, 0)
  int material = 0;
};

struct Ray {
  Eigen::Vector3f origin, dir;  // dir need not be unit; t is in units of |dir|
};

struct Hit {
  float t = 0;
  Eigen::Vector3f point, normal;  // world
  Eigen::Vector2f face_uv;        // along-face horizontal coordinate and height (for facade patterns)
  int material = 0;
};

// A painted line parallel to the road's axis, `offset_m` from it (y = road_centre_y_m + offset_m), 2 x
// half_width_m wide; solid when dash_period_m is 0, else painted where fmod(|x| + 100, period) < dash_on_m.
struct LaneLine {
  float offset_m = 0.0f;
  float dash_on_m = 0.0f, dash_period_m = 0.0f;
  float half_width_m = 0.08f;
};

// The ground: z = 0 everywhere; its material is `road` inside the street (|y - c| < road_half_width_m) and
// the cross street (|x - junction_x_m| < junction_half_width_m when has_junction), `grass` elsewhere and in a
// central reservation (|y - c| < median_half_width_m); `lines` are painted on the main road outside the
// junction.
struct GroundLayout {
  float road_centre_y_m = 0.0f;  // the street's axis is the line y = road_centre_y_m
  float road_half_width_m = 4.0f;
  float median_half_width_m = 0.0f;
  bool has_junction = false;
  float junction_x_m = 30.0f, junction_half_width_m = 4.0f;
  std::vector<LaneLine> lines;
  int road = 0, marking = 0, grass = 0;  // material indices

  // Whether [x0, x1] comes within margin_m of the cross street (false without one).
  bool meets_junction(float x0, float x1, float margin_m) const {
    return has_junction && x1 > junction_x_m - junction_half_width_m - margin_m &&
           x0 < junction_x_m + junction_half_width_m + margin_m;
  }
};

class Scene {
 public:
  std::vector<Material> materials;
  std::vector<Primitive> primitives;
  GroundLayout ground;
  float max_height_m = 30.0f;  // nothing is higher: rays above it escape

  // Bins primitives into the 2D grid; call after the primitives are final.
  void build(float cell_m = 4.0f, float half_extent_m = 140.0f);
  // Nearest hit with 0 < t < t_max.
  bool intersect(const Ray& ray, float t_max, Hit& hit) const;
  // Any hit with 0 < t < t_max (shadow rays).
  bool occluded(const Ray& ray, float t_max) const;
  const Material& material(int i) const { return materials[static_cast<size_t>(i)]; }

 private:
  template <bool kAnyHit>
  bool trace(const Ray& ray, float t_max, Hit* hit) const;
  float cell_m_ = 4.0f, origin_m_ = -140.0f;
  int cells_ = 0;
  std::vector<std::vector<int>> grid_;  // primitive indices per cell, row-major (iy * cells + ix)
};

}  // namespace i2p::synth
