// KITTI on disk: the object layout (ROOT/training/{image_2,velodyne,calib}/ID.*) and the odometry layout
// (ROOT/sequences/NN/{image_2,velodyne}/ID.*, ROOT/sequences/NN/calib.txt with P0..P3 and Tr).
// Optional precomputed depth priors sit beside the images: .../depth/ID.npy and .../confidence/ID.npy.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "i2p/common/result.hpp"
#include "i2p/data/image.hpp"
#include "i2p/data/point_cloud.hpp"
#include "i2p/geometry/camera.hpp"
#include "i2p/geometry/pose.hpp"

namespace i2p::data {

struct KittiCalibration {
  Eigen::Matrix<double, 3, 4> P2;  // cam 2 projection (rectified)
  Eigen::Matrix3d K;               // P2[:, :3]
  Eigen::Vector3d t_cam2_cam0_m;   // K^-1 P2[:, 3], cam 2's offset from the rectified cam 0
  geometry::Pose T_cam2_velo;      // LiDAR -> camera 2
};

// Object split calib file: T_cam2_velo = [I | t_cam2_cam0] * R0_rect * Tr_velo_to_cam (each padded to 4x4).
Result<KittiCalibration> parse_object_calibration(const std::string& text, const std::string& what);
// Odometry calib.txt: T_cam2_velo = [I | t_cam2_cam0] * Tr (Tr maps velo to the rectified cam 0).
Result<KittiCalibration> parse_odometry_calibration(const std::string& text, const std::string& what);

enum class KittiLayout { kObject, kOdometry };

struct KittiFrameRef {
  std::string id;  // object: "000123"; odometry: "09/000123"
  KittiLayout layout = KittiLayout::kObject;
  std::filesystem::path image, velodyne, calib;
  std::filesystem::path depth_npy, confidence_npy;  // may not exist
};

// The highest beam of KITTI's Velodyne HDL-64E above its horizontal plane (deg; the sensor's data sheet).
inline constexpr double kKittiScannerTopElevationDeg = 2.0;

struct KittiFrame {
  std::string id;
  ImageRgb8 image;                 // full-size cam 2 image
  geometry::PinholeCamera camera;  // K at the full image size
  PointCloud cloud_velo;           // full scan in the LiDAR frame
  geometry::Pose T_cam_velo;       // = T_cam2_velo
};

class KittiDataset {
 public:
  // Detects the layout: ROOT/training (object) or ROOT/sequences (odometry).
  static Result<KittiDataset> open(const std::filesystem::path& root);
  KittiLayout layout() const { return layout_; }
  const std::filesystem::path& root() const { return root_; }
  const std::vector<KittiFrameRef>& frames() const { return frames_; }
  // Keeps the frames with the given ids (order as given); an unknown id is a NOT_FOUND error.
  Status select(const std::vector<std::string>& ids);
  // Keeps the odometry frames of the given sequences ("09", "10").
  Status select_sequences(const std::vector<std::string>& sequences);
  static Result<KittiFrame> load(const KittiFrameRef& ref);

 private:
  KittiLayout layout_ = KittiLayout::kObject;
  std::filesystem::path root_;
  std::vector<KittiFrameRef> frames_;
};

}  // namespace i2p::data
