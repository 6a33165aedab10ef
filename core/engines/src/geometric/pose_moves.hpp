// Small pose operations of the geometric engine's search (private to the engine).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <vector>

#include "i2p/geometry/metrics.hpp"
#include "i2p/geometry/pose.hpp"

namespace i2p::engines::geometric {

// About `count` indices spread evenly over 0..n-1 (all of them when n <= count).
inline std::vector<Eigen::Index> even_subset(Eigen::Index n, int count) {
  std::vector<Eigen::Index> idx;
  if (n <= 0) return idx;
  const double step = std::max(1.0, static_cast<double>(n) / count);
  for (double i = 0; i < static_cast<double>(n); i += step) idx.push_back(static_cast<Eigen::Index>(i));
  return idx;
}

// T with the camera moved forward by d_m along its optical axis (camera-frame points move by -d_m along z).
inline geometry::Pose slid_along_axis(const geometry::Pose& T, double d_m) {
  return geometry::Pose(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, -d_m)) * T;
}

// T with the camera turned by yaw_deg about its own y axis (its centre stays put).
inline geometry::Pose turned_about_camera(const geometry::Pose& T, double yaw_deg) {
  return geometry::Pose::from_yaw_y(yaw_deg * M_PI / 180.0, Eigen::Vector3d::Zero()) * T;
}

// Whether T is within rte_m metres and rre_deg degrees (geodesic) of any of the poses.
inline bool near_any(const geometry::Pose& T, const std::vector<geometry::Pose>& poses, double rte_m,
                     double rre_deg) {
  return std::any_of(poses.begin(), poses.end(), [&](const geometry::Pose& F) {
    const auto e = geometry::pose_error(T, F);
    return e.rte_m < rte_m && e.rre_geodesic_deg < rre_deg;
  });
}

}  // namespace i2p::engines::geometric
