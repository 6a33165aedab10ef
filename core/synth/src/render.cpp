// Camera image (Lambert shading under a sun with cast shadows, sky, aerial haze, sensor noise) and LiDAR
// scan of a scene, both by ray casting through Scene.
#include <algorithm>
#include <cmath>

#include "i2p/data/random.hpp"
#include "i2p/synth/generator.hpp"

namespace i2p::synth {

namespace {

float hash3(int x, int y, int z) {
  std::uint64_t h = data::mix64((static_cast<std::uint64_t>(static_cast<std::uint32_t>(x)) << 42) ^
                                (static_cast<std::uint64_t>(static_cast<std::uint32_t>(y)) << 21) ^
                                static_cast<std::uint32_t>(z));
  return static_cast<float>(h >> 40) * (1.0f / 16777216.0f);
}

// Trilinear value noise in [0, 1].
float value_noise(const Eigen::Vector3f& p) {
  const float fx = std::floor(p.x()), fy = std::floor(p.y()), fz = std::floor(p.z());
  const int x = static_cast<int>(fx), y = static_cast<int>(fy), z = static_cast<int>(fz);
  const float u = p.x() - fx, v = p.y() - fy, w = p.z() - fz;
  auto lerp = [](float a, float b, float t) { return a + (b - a) * t; };
  const float c00 = lerp(hash3(x, y, z), hash3(x + 1, y, z), u),
              c10 = lerp(hash3(x, y + 1, z), hash3(x + 1, y + 1, z), u);
  const float c01 = lerp(hash3(x, y, z + 1), hash3(x + 1, y, z + 1), u),
              c11 = lerp(hash3(x, y + 1, z + 1), hash3(x + 1, y + 1, z + 1), u);
  return lerp(lerp(c00, c10, v), lerp(c01, c11, v), w);
}

float fract(float x) { return x - std::floor(x); }

constexpr float kFarM = 250.0f;

Eigen::Vector3f albedo_at(const Material& m, const Hit& h) {
  const Eigen::Vector3f& p = h.point;
  const float n1 = value_noise(p * 0.7f) - 0.5f, n2 = value_noise(p * 6.0f) - 0.5f;
  switch (m.pattern) {
    case Pattern::kFacade: {
      const float u = fract(h.face_uv.x() / m.spacing_m), v = fract(h.face_uv.y() / m.floor_m);
      const bool window = h.face_uv.y() > 0.8f && std::abs(h.normal.z()) < 0.5f && u > 0.25f && u < 0.75f &&
                          v > 0.35f && v < 0.8f;
      if (window) return m.albedo2 * (1.0f + 0.6f * n1);
      const bool frame = std::abs(h.normal.z()) < 0.5f && ((u > 0.2f && u < 0.8f && v > 0.3f && v < 0.85f));
      return m.albedo * (frame ? 0.75f : 1.0f) * (1.0f + m.texture * (2 * n1 + n2));
    }
    case Pattern::kAsphalt:
      return m.albedo * (1.0f + m.texture * (3 * n1 + 2 * n2));
    case Pattern::kGrass:
    case Pattern::kFoliage: {
      const float n3 = value_noise(p * 15.0f) - 0.5f;
      return m.albedo * std::max(0.2f, 1.0f + m.texture * (2 * n1 + 2 * n2 + 2 * n3));
    }
    default:
      return m.albedo * (1.0f + m.texture * (2 * n1 + n2));
  }
}

Eigen::Vector3f sky(const Eigen::Vector3f& dir_unit, const Eigen::Vector3f& sun) {
  const float e = std::clamp(dir_unit.z(), 0.0f, 1.0f);
  const Eigen::Vector3f horizon(0.78f, 0.82f, 0.88f), zenith(0.3f, 0.45f, 0.78f);
  Eigen::Vector3f c = horizon + (zenith - horizon) * std::sqrt(e);
  const float glow = std::pow(std::max(0.0f, dir_unit.dot(sun)), 64.0f);
  return c + Eigen::Vector3f(1.0f, 0.95f, 0.85f) * glow;
}

}  // namespace

void render_camera(const Scene& scene, const geometry::PinholeCamera& camera,
                   const geometry::Pose& T_world_cam, const Eigen::Vector3f& sun, double pixel_noise,
                   std::uint64_t seed, data::ImageRgb8& image, data::GridF& depth_m) {
  const int W = camera.width, H = camera.height;
  image = data::ImageRgb8{W, H, std::vector<std::uint8_t>(static_cast<size_t>(W) * H * 3)};
  depth_m = data::GridF(W, H, 0.0f);
  const Eigen::Matrix3f R = T_world_cam.rotation().cast<float>();
  const Eigen::Vector3f origin = T_world_cam.translation_m().cast<float>();
  data::Rng rng(seed);
  const Eigen::Vector3f haze(0.75f, 0.78f, 0.82f);
  for (int r = 0; r < H; ++r)
    for (int c = 0; c < W; ++c) {
      // The camera ray has z_cam = 1, so the hit parameter t is the z-depth.
      const Eigen::Vector3f d = R * camera.ray_unnormalised({c, r}).cast<float>();
      Hit h;
      Eigen::Vector3f colour;
      // Nothing beyond kFarM (m along the ray) is modelled: the ground plane is cut there and reads as sky.
      if (scene.intersect({origin, d}, kFarM / d.norm(), h)) {
        depth_m.at(c, r) = h.t;
        const Material& m = scene.material(h.material);
        Eigen::Vector3f n = h.normal;
        if (n.dot(d) > 0) n = -n;
        const float lambert = std::max(0.0f, n.dot(sun));
        const bool lit = lambert > 0 && !scene.occluded({h.point + 0.02f * n, sun}, 300.0f);
        const float ambient = 0.3f + 0.12f * n.z();
        colour = albedo_at(m, h) * (ambient + (lit ? 0.85f * lambert : 0.0f));
        if (m.pattern == Pattern::kGlass || m.pattern == Pattern::kCarPaint) {  // a little sky reflection
          const Eigen::Vector3f refl = (d.normalized() - 2 * d.normalized().dot(n) * n);
          colour += 0.15f * sky(refl, sun);
        }
        const float dist = h.t * d.norm();
        colour = haze + (colour - haze) * std::exp(-dist / 400.0f);
      } else {
        colour = sky(d.normalized(), sun);
      }
      std::uint8_t* px = &image.rgb[(static_cast<size_t>(r) * W + c) * 3];
      for (int k = 0; k < 3; ++k) {
        const double v = 255.0 * std::pow(std::clamp(static_cast<double>(colour[k]), 0.0, 1.0), 1.0 / 2.2) +
                         pixel_noise * rng.normal();
        px[k] = static_cast<std::uint8_t>(std::clamp(std::lround(v), 0L, 255L));
      }
    }
}

LidarSettings LidarSettings::hdl32e() {
  LidarSettings s;
  s.upper_top_deg = 10.67;
  s.upper_bottom_deg = -30.67;
  s.upper_beams = 32;
  s.lower_beams = 0;
  s.azimuth_step_deg = 0.33;
  s.max_range_m = 80.0;
  s.min_range_m = 1.0;
  s.mount_height_m = 1.84;
  return s;
}

std::vector<double> LidarSettings::beam_elevations_deg() const {
  std::vector<double> e;
  auto block = [&](double top, double bottom, int n) {
    for (int k = 0; k < n; ++k) e.push_back(n == 1 ? top : top + (bottom - top) * k / (n - 1));
  };
  block(upper_top_deg, upper_bottom_deg, upper_beams);
  block(lower_top_deg, lower_bottom_deg, lower_beams);
  return e;
}

data::PointCloud simulate_scan(const Scene& scene, const LidarSettings& s, std::uint64_t seed) {
  return simulate_scan(scene, s, geometry::Pose::from_translation({0, 0, s.mount_height_m}), seed);
}

data::PointCloud simulate_scan(const Scene& scene, const LidarSettings& s,
                               const geometry::Pose& T_world_lidar, std::uint64_t seed) {
  const std::vector<double> elevations = s.beam_elevations_deg();
  const int steps = static_cast<int>(std::lround(360.0 / s.azimuth_step_deg));
  data::Rng rng(seed);
  std::vector<float> xyzi;
  xyzi.reserve(static_cast<size_t>(steps) * elevations.size() * 2);
  const Eigen::Vector3f origin = T_world_lidar.translation_m().cast<float>();
  const Eigen::Matrix3f R_world_lidar = T_world_lidar.rotation().cast<float>();
  for (double el_deg : elevations) {
    const double el = el_deg * M_PI / 180.0;
    for (int a = 0; a < steps; ++a) {
      const double az = -M_PI + (a + 0.5) * 2 * M_PI / steps;
      const Eigen::Vector3f d(static_cast<float>(std::cos(el) * std::cos(az)),
                              static_cast<float>(std::cos(el) * std::sin(az)),
                              static_cast<float>(std::sin(el)));
      const Eigen::Vector3f d_world = R_world_lidar * d;
      Hit h;
      if (!scene.intersect({origin, d_world}, static_cast<float>(s.max_range_m), h)) continue;
      const Material& m = scene.material(h.material);
      double range = h.t + s.range_noise_m * rng.normal();
      if (s.foliage_depth_m > 0 && m.pattern == Pattern::kFoliage)
        range += std::min(LidarSettings::kFoliageDepthCap * s.foliage_depth_m,
                          -s.foliage_depth_m * std::log(1.0 - rng.uniform()));
      // Returns fade with range on dark surfaces; a few vanish at random.
      const double p_drop = s.dropout + 0.5 * std::pow(range / s.max_range_m, 2) * (1.0 - m.reflectance);
      if (rng.uniform() < p_drop || range < s.min_range_m) continue;
      const double incidence = std::abs(static_cast<double>(h.normal.dot(d_world)));
      const double intensity =
          std::clamp(m.reflectance * (0.55 + 0.45 * incidence) + 0.03 * rng.normal(), 0.0, 1.0);
      const Eigen::Vector3f p = d * static_cast<float>(range);  // LiDAR frame: origin at the sensor
      xyzi.insert(xyzi.end(), {p.x(), p.y(), p.z(), static_cast<float>(intensity)});
    }
  }
  data::PointCloud cloud;
  const auto n = static_cast<Eigen::Index>(xyzi.size() / 4);
  cloud.xyz_m.resize(3, n);
  cloud.intensity.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    cloud.xyz_m.col(i) << xyzi[static_cast<size_t>(4 * i)], xyzi[static_cast<size_t>(4 * i + 1)],
        xyzi[static_cast<size_t>(4 * i + 2)];
    cloud.intensity[i] = xyzi[static_cast<size_t>(4 * i + 3)];
  }
  return cloud;
}

}  // namespace i2p::synth
