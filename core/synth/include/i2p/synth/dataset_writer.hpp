// Writing synthetic frames in the KITTI object layout, and the simple scan statistics that compare them with
// real KITTI scans.
#pragma once

#include <filesystem>
#include <string>

#include "i2p/common/result.hpp"
#include "i2p/synth/generator.hpp"

namespace i2p::synth {

// ROOT/training/{image_2/ID.png, velodyne/ID.bin, calib/ID.txt, depth/ID.npy, confidence/ID.npy,
// depth_gt/ID.npy}. depth is the simulated prior (metres), confidence its UniDepthV2-style uncertainty,
// depth_gt the exact depth.
Status write_kitti_frame(const SyntheticFrame& frame, const std::filesystem::path& root,
                         const std::string& id);

struct ScanStats {
  long points = 0;
  double range_share[5] = {0, 0, 0, 0, 0};  // ranges 0-10, 10-20, 20-40, 40-80, >= 80 m
  double median_range_m = 0;
  double frustum_share = 0;  // share of points projecting into the camera image (z > 0.1 m)
  double ground_share = 0;   // share of points below 1.4 m under the sensor (z_velo < -1.4 m)
  double mean_intensity = 0;
};
ScanStats scan_stats(const data::PointCloud& cloud_velo, const geometry::Pose& T_cam_velo,
                     const geometry::PinholeCamera& camera);

// The image with the scan's points drawn on it, coloured by depth (near red .. far blue).
data::ImageRgb8 lidar_overlay(const data::ImageRgb8& image, const data::PointCloud& cloud_velo,
                              const geometry::Pose& T_cam_velo, const geometry::PinholeCamera& camera);

}  // namespace i2p::synth
