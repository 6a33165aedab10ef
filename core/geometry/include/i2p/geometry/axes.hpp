// Axis conventions between sensor frames.
#pragma once

#include <Eigen/Core>

#include "i2p/geometry/pose.hpp"

namespace i2p::geometry {

// The rotation from a LiDAR's axes (x forward, y left, z up) to a camera's (x right, y down, z forward):
// x_cam = -y_lidar, y_cam = -z_lidar, z_cam = x_lidar.
inline Eigen::Matrix3d R_camaxes_lidar() {
  Eigen::Matrix3d R;
  R << 0, -1, 0, 0, 0, -1, 1, 0, 0;
  return R;
}

}  // namespace i2p::geometry
