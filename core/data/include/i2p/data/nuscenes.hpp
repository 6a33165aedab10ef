// nuScenes in the devkit's layout:
//   ROOT/<version>/{sensor,calibrated_sensor,sample_data,ego_pose,sample,scene,log}.json   the tables
//   ROOT/samples/<CHANNEL>/*.jpg | *.pcd.bin   key frames (2 Hz);  ROOT/sweeps/<CHANNEL>/*   the frames
//   between ROOT/depth/<camera sample_data token>.npy, ROOT/confidence/<token>.npy   optional precomputed
//   priors
// One pair per key-frame sample: the camera's key frame and LIDAR_TOP's, which the devkit takes at nearly but
// not exactly the same time. Frames: global (the map), ego (the vehicle at one timestamp: x forward, y left,
// z up), sensor (calibrated_sensor, relative to ego; LIDAR_TOP: x right, y forward, z up; cameras: x right,
// y down, z forward). Only the fields the registration needs are kept; the tables are streamed, so
// v1.0-trainval's large tables cost only the records of the chosen camera and LIDAR_TOP.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "i2p/common/result.hpp"
#include "i2p/data/image.hpp"
#include "i2p/data/point_cloud.hpp"
#include "i2p/geometry/camera.hpp"
#include "i2p/geometry/pose.hpp"

namespace i2p::data {

// LiDAR sweeps merged per sample: the key frame and the 9 before it (0.45 s at 20 Hz), the usual nuScenes
// setting (mmdetection3d's multi-sweep loader), which gives a 32-beam scan the density the paper's 40,960
// points need after the 0.1 m voxel grid.
inline constexpr int kNuscenesDefaultSweeps = 10;
// Points within this distance of the sensor along both x and y are the vehicle's own returns (the devkit's
// remove_close), m.
inline constexpr double kNuscenesEgoRadiusM = 1.0;
inline constexpr const char* kNuscenesLidarChannel = "LIDAR_TOP";
// The highest beam of nuScenes' LIDAR_TOP (a Velodyne HDL-32E) above its horizontal plane (deg; data sheet).
inline constexpr double kNuscenesScannerTopElevationDeg = 10.67;

struct NuscenesOptions {
  std::string version = "v1.0-mini";  // v1.0-mini | v1.0-trainval | v1.0-test (any folder name under ROOT)
  std::string camera = "CAM_FRONT";
  std::vector<std::string> scenes;      // scene names ("scene-0061"); empty = all
  int sweeps = kNuscenesDefaultSweeps;  // >= 1; 1 = the key frame only
};

struct NuscenesSampleRef {
  std::string sample_token, scene_name, location;
  std::int64_t timestamp_us = 0;
  std::string camera_token, lidar_token;  // sample_data tokens of the two key frames
  std::filesystem::path image, lidar;
  std::filesystem::path depth_npy, confidence_npy;  // may not exist
};

struct NuscenesFrame {
  std::string id;                  // the sample token
  ImageRgb8 image;                 // full size
  geometry::PinholeCamera camera;  // the calibrated_sensor's camera_intrinsic at the full size
  PointCloud cloud_lidar;      // in the key frame's LIDAR_TOP frame, the sweeps merged; intensity in [0, 1]
  geometry::Pose T_cam_lidar;  // the ground truth (nuscenes_T_cam_lidar)
  int sweeps_used = 0, sweeps_requested = 0;
  std::string sweeps_note;  // why fewer sweeps than requested were merged; empty when all were
};

// The devkit's chain from a LiDAR sweep to a camera image taken at another time: sensor -> ego at the LiDAR's
// timestamp -> global -> ego at the camera's timestamp -> camera:
//   T_cam_lidar = T_ego_cam^-1 * T_global_ego(t_cam)^-1 * T_global_ego(t_lidar) * T_ego_lidar.
geometry::Pose nuscenes_T_cam_lidar(const geometry::Pose& T_ego_lidar,
                                    const geometry::Pose& T_global_ego_at_lidar,
                                    const geometry::Pose& T_global_ego_at_cam,
                                    const geometry::Pose& T_ego_cam);

// A devkit pose: translation (m) and rotation as a unit quaternion in the order [w, x, y, z].
// INVALID_ARGUMENT when the quaternion is far from unit length (more than 1e-3).
Result<geometry::Pose> nuscenes_pose(const std::vector<double>& translation_m,
                                     const std::vector<double>& rotation_wxyz, const std::string& what);

// LIDAR_TOP .pcd.bin: packed little-endian float32 (x, y, z, intensity 0..255, ring index) per point. The
// intensity is divided by 255 (KITTI's reflectance range); the ring index is dropped.
Result<PointCloud> read_nuscenes_pcd_bin(const std::filesystem::path& path);
// The same from bytes (what names the source in errors).
Result<PointCloud> parse_nuscenes_pcd_bin(const void* data, size_t bytes, const std::string& what);

class NuscenesDataset {
 public:
  // Reads the tables; NOT_FOUND names a missing folder, table or channel, INVALID_ARGUMENT a malformed record
  // or a token that points nowhere (a dangling token). Samples are ordered by scene name, then time.
  static Result<NuscenesDataset> open(const std::filesystem::path& root, const NuscenesOptions& options);
  const std::filesystem::path& root() const { return root_; }
  const NuscenesOptions& options() const { return options_; }
  const std::vector<NuscenesSampleRef>& samples() const { return samples_; }
  // Keeps the samples with the given tokens (order as given); an unknown token is NOT_FOUND.
  Status select(const std::vector<std::string>& sample_tokens);
  // Image, intrinsics, merged sweeps and the ground truth of one sample.
  Result<NuscenesFrame> load(const NuscenesSampleRef& ref) const;
  // The ground truth between two sample_data records (camera, LiDAR) of this dataset.
  Result<geometry::Pose> T_cam_lidar(const std::string& camera_token, const std::string& lidar_token) const;

  struct Tables;  // defined in nuscenes.cpp

 private:
  std::filesystem::path root_;
  NuscenesOptions options_;
  std::shared_ptr<const Tables> tables_;
  std::vector<NuscenesSampleRef> samples_;
};

}  // namespace i2p::data
