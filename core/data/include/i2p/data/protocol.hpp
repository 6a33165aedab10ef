// The evaluation protocol of the KITTI baselines (shared/guide/protocol.md), as settings and a pipeline:
//   image (and its depth prior) resized by image_scale, then cropped to crop_height x crop_width (centre crop
//   for evaluation, random crop for training), K scaled and shifted accordingly;
//   cloud in the camera frame, voxel grid of voxel_m, sampled to num_points;
//   perturbation P: t_x, t_z ~ U(-max_translation_m, max_translation_m), t_y = 0, yaw about the camera's y
//   axis ~ U(-max_yaw_rad, max_yaw_rad); the engine gets P * cloud and must return T_gt = P^-1.
#pragma once

#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "i2p/common/result.hpp"
#include "i2p/data/depth_prior.hpp"
#include "i2p/data/image.hpp"
#include "i2p/data/point_cloud.hpp"
#include "i2p/geometry/camera.hpp"
#include "i2p/geometry/pose.hpp"

namespace i2p::data {

struct ProtocolSettings {
  double image_scale = 0.5;
  int crop_width = 512;   // px, after scaling
  int crop_height = 160;  // px
  double voxel_m = 0.1;
  int num_points = 40960;
  double max_translation_m = 10.0;
  double max_yaw_rad = M_PI;

  static ProtocolSettings kitti() { return {}; }
  // The paper's nuScenes input: 1600x900 scaled by 0.2 to 320x180, centre-cropped to 320x160; 40,960 points.
  static ProtocolSettings nuscenes() {
    ProtocolSettings s;
    s.image_scale = 0.2;
    s.crop_width = 320;
    return s;
  }
  Status validate() const;
};

// The named presets: "kitti" or "nuscenes" (INVALID_ARGUMENT naming the choices otherwise).
Result<ProtocolSettings> protocol_by_name(const std::string& name);

enum class CropMode { kCentre, kRandom };

// What a registration engine receives: nothing here is ground truth.
struct RegistrationInput {
  std::string id;
  ImageRgb8 image;                 // the cropped image
  geometry::PinholeCamera camera;  // intrinsics of the cropped image
  SharedDepthPrior prior;          // same size as the image (may be empty when the engine needs none)
  PointCloud cloud;                // in the cloud's own frame
  std::optional<geometry::Pose> T_cam_cloud_init;  // optional initial guess
  // Where the scanner that took the cloud sat, in the camera frame (metres): the translation of the rig's
  // T_cam_lidar calibration, e.g. KITTI's LiDAR ~0.27 m behind and 0.08 m above camera 2. It says nothing
  // about the cloud's frame (the unknown), only the rig; absent for clouds without one viewpoint (maps,
  // merged scans).
  std::optional<Eigen::Vector3d> scanner_origin_cam_m;
  // The elevation of the scanner's highest beam above the camera's horizontal plane (deg; HDL-64E +2.0,
  // HDL-32E +10.67), read with scanner_origin_cam_m: above it, from that origin, the scanner saw nothing.
  // Absent when unknown.
  std::optional<double> scanner_top_elevation_deg;
};

// Named figures about the data behind a sample (e.g. {"sweeps", 3} when fewer LiDAR sweeps than asked were
// merged); reported beside the engine's diagnostics.
using DataDiagnostics = std::vector<std::pair<std::string, double>>;

struct Sample {
  RegistrationInput input;
  std::string frame_id;
  geometry::Pose T_cam_cloud_gt;  // = P^-1
  DataDiagnostics diagnostics;
};

// One frame before perturbation: full-size image, its camera and depth prior, and the cloud in the camera
// frame already voxelised (make_protocol_frame does it once; every perturbation of the frame reuses it).
struct ProtocolFrame {
  std::string id;
  ImageRgb8 image;
  geometry::PinholeCamera camera;
  DepthPrior prior;
  PointCloud cloud_cam_voxelised;
  std::optional<Eigen::Vector3d> scanner_origin_cam_m;  // copied to every sample (RegistrationInput's field)
  std::optional<double> scanner_top_elevation_deg;      // copied to every sample (RegistrationInput's field)
  DataDiagnostics diagnostics;                          // copied to every sample
};

ProtocolFrame make_protocol_frame(std::string id, ImageRgb8 image, const geometry::PinholeCamera& camera,
                                  DepthPrior prior, const PointCloud& cloud_cam,
                                  const ProtocolSettings& settings);

// Where the protocol's crop window lies for an image of width x height: the image is resized to
// resized_width x resized_height (image_scale, rounded like cv2.resize) and cropped at (x0, y0) to
// crop_width x crop_height. INVALID_ARGUMENT when the resized image is smaller than the crop.
struct ViewWindow {
  int resized_width = 0, resized_height = 0;
  int x0 = 0, y0 = 0;
};
Result<ViewWindow> view_window(int width, int height, const ProtocolSettings& settings, CropMode mode,
                               Rng& rng);

// The image-side preparation: resize by image_scale and crop (the prior exactly like the image).
struct PreparedView {
  ImageRgb8 image;
  geometry::PinholeCamera camera;
  DepthPrior prior;
  int crop_x0 = 0, crop_y0 = 0;  // in the resized image
};
Result<PreparedView> prepare_view(const ImageRgb8& image, const geometry::PinholeCamera& camera,
                                  const DepthPrior& prior, const ProtocolSettings& settings, CropMode mode,
                                  Rng& rng);

geometry::Pose random_perturbation(const ProtocolSettings& settings, Rng& rng);

// A full sample; deterministic in (frame, settings, mode, seed).
Result<Sample> make_sample(const ProtocolFrame& frame, const ProtocolSettings& settings, CropMode mode,
                           std::uint64_t seed);

}  // namespace i2p::data
