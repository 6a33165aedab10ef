// Synthetic KITTI-like frames: a procedural street scene (scene.hpp), a camera image with its exact depth,
// a simulated Velodyne HDL-64E scan, the calibration, and the simulated UniDepth-like prior.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "i2p/common/result.hpp"
#include "i2p/data/image.hpp"
#include "i2p/data/point_cloud.hpp"
#include "i2p/data/prior_models.hpp"
#include "i2p/data/simulated_prior.hpp"
#include "i2p/geometry/camera.hpp"
#include "i2p/geometry/pose.hpp"
#include "i2p/synth/scene.hpp"

namespace i2p::synth {

// Kinds of road scene (docs/data-and-protocol.md, "Scene families", has a picture of each).
//   urban     the original generator: facades, sidewalks, street trees, parked cars, a cross street
//   highway   two carriageways of 2-3 lanes, guard rails, continuous hedges, tree lines or noise walls,
//             dashed lane lines, sparse posts, signs and gantries, a few vehicles
//   rural     a two-lane road lined by trees with gaps, fields, fences, far houses, delineator posts
//   suburban  an open street of detached houses with gaps, front yards, parked cars with gaps
//   corridor  built to be ambiguous: one straight road between continuous uniform walls or hedges, solid
//             lines only, nothing along it (every cross-section alike)
//   mixed     a seeded draw of urban, highway, rural and suburban (corridor is never drawn)
enum class SceneFamily { kUrban, kHighway, kRural, kSuburban, kCorridor, kMixed };
inline constexpr SceneFamily kDefaultSceneFamily = SceneFamily::kUrban;
Result<SceneFamily> parse_scene_family(const std::string& name);
std::string scene_family_name(SceneFamily family);
std::vector<SceneFamily> all_scene_families();  // every family except kMixed, in the order above
// The family a seed's scene is drawn from: `family` itself unless kMixed.
SceneFamily resolve_scene_family(SceneFamily family, std::uint64_t seed);

struct LidarSettings {
  // Beams in two evenly spaced blocks. HDL-64E (KITTI): an upper block of 32 beams from +2.0 to -8.33 deg
  // (1/3 deg apart) and a lower block of 32 from -8.83 to -24.8 deg (about 1/2 deg apart).
  double upper_top_deg = 2.0, upper_bottom_deg = -8.33, lower_top_deg = -8.83, lower_bottom_deg = -24.8;
  int upper_beams = 32, lower_beams = 32;
  // Azimuth step: 0.17 deg gives KITTI's 100-130k points per scan (the shared KITTI scans measure 0.18 deg
  // between ring neighbours).
  double azimuth_step_deg = 0.17;
  double max_range_m = 120.0, min_range_m = 2.5;
  double range_noise_m = 0.02;
  double dropout = 0.04;         // random loss of returns
  double mount_height_m = 1.73;  // above the road, as KITTI's Velodyne
  // Foliage (Pattern::kFoliage) is porous to a real scanner: its returns come from leaves behind the crown's
  // outer surface, which the camera (and a depth network) sees. With foliage_depth_m > 0 (m) a return from
  // foliage lies an exponential depth of that mean behind the surface, cut at kFoliageDepthCap times it;
  // 0: on the surface, and the scan draws exactly what it draws without this option.
  double foliage_depth_m = 0;
  static constexpr double kFoliageDepthCap = 3.0;

  // nuScenes' LIDAR_TOP, an HDL-32E: 32 beams from +10.67 to -30.67 deg (1.33 deg apart), 20 Hz, so about
  // 1,090 firings per turn (0.33 deg) and ~35k points per sweep; 1.84 m above the road.
  static LidarSettings hdl32e();
  std::vector<double> beam_elevations_deg() const;
};

struct SynthSettings {
  geometry::PinholeCamera camera{721.5377, 721.5377, 609.5593, 172.854, 1242, 375};  // KITTI cam 2
  LidarSettings lidar;
  SceneFamily scene_family = kDefaultSceneFamily;
  data::PriorLevel prior_level = data::PriorLevel::kDefault;
  data::PriorModel prior_model = data::PriorModel::kLayered;  // prior_models.hpp
  double pixel_noise = 2.0;                                   // std of the image noise in 8-bit levels
};

struct SceneInfo {
  std::string family;  // scene_family_name of the resolved family
  std::string style;   // the family's variant, e.g. urban: "urban", "suburban" or "open"
  bool repetitive = false, low_texture = false, junction = false;
  int primitives = 0;
};

struct SyntheticFrame {
  data::ImageRgb8 image;
  geometry::PinholeCamera camera;
  data::GridF depth_gt_m;         // exact z-depth of every pixel, 0 = sky
  data::PointCloud cloud_velo;    // the scan in the LiDAR frame, with intensity
  geometry::Pose T_cam_velo;      // LiDAR -> camera 2
  Eigen::Vector3d t_cam2_cam0_m;  // cam 2's offset from cam 0 (KITTI's P2 offset)
  data::SimulatedPrior prior;     // from depth_gt_m at settings.prior_level
  SceneInfo info;
};

// Deterministic in (seed, family); the urban family's scenes are those of the generator before families.
Scene generate_scene(std::uint64_t seed, SceneInfo* info = nullptr, SceneFamily family = kDefaultSceneFamily);
// Removes the primitives whose ground footprint meets the corridor x0 <= x <= x1, |y - y_centre| <=
// half_width and rebuilds the scene's grid: a free path for a vehicle driving along the street.
void clear_corridor(Scene& scene, float x0_m, float x1_m, float y_centre_m, float half_width_m);
// The scan of `scene` from a LiDAR at (0, 0, mount_height_m), points in the LiDAR frame, ring-major order.
data::PointCloud simulate_scan(const Scene& scene, const LidarSettings& settings, std::uint64_t seed);
// The same from a LiDAR at T_world_lidar (mount_height_m unused): one instantaneous sweep.
data::PointCloud simulate_scan(const Scene& scene, const LidarSettings& settings,
                               const geometry::Pose& T_world_lidar, std::uint64_t seed);
// Camera image and exact depth of `scene` seen from T_world_cam.
void render_camera(const Scene& scene, const geometry::PinholeCamera& camera,
                   const geometry::Pose& T_world_cam, const Eigen::Vector3f& sun_dir_world,
                   double pixel_noise, std::uint64_t seed, data::ImageRgb8& image, data::GridF& depth_m);

SyntheticFrame make_synthetic_frame(std::uint64_t seed, const SynthSettings& settings = {});
// The frame of a given scene (e.g. a generated one with primitives added): what make_synthetic_frame does
// after generate_scene(seed, &info, settings.scene_family); settings.scene_family is not read.
SyntheticFrame render_synthetic_frame(const Scene& scene, const SceneInfo& info, std::uint64_t seed,
                                      const SynthSettings& settings = {});

// The frame's calibration in KITTI's object format (P0..P3, R0_rect, Tr_velo_to_cam, Tr_imu_to_velo), so
// the KITTI loaders read it unchanged.
std::string kitti_calibration_text(const SyntheticFrame& frame);

}  // namespace i2p::synth
