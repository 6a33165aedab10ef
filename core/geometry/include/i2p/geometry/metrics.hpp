// Registration metrics exactly as the published KITTI baselines compute them (shared/guide/protocol.md):
//   P_diff = inv(T_pred) * T_gt,  RTE = ||t(P_diff)|| (m),
//   RRE = |a| + |b| + |c| with (a, b, c) = scipy's Rotation.as_euler('xzy', degrees=True) of R(P_diff),
//   geodesic = acos((trace(R) - 1) / 2) (deg), success = RTE < 2 m and RRE < 5 deg.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "i2p/geometry/pose.hpp"

namespace i2p::geometry {

// Extrinsic 'xzy' Euler angles (radians) as scipy returns them for the lower-case sequence "xzy":
// R = R_y(c) * R_z(b) * R_x(a), returned as (a, b, c); b in [-pi/2, pi/2]. In gimbal lock (|b| = pi/2)
// c is set to 0, as scipy does.
Eigen::Vector3d euler_xzy_extrinsic_rad(const Eigen::Matrix3d& R);
// The inverse: R_y(c) * R_z(b) * R_x(a).
Eigen::Matrix3d rotation_from_euler_xzy_extrinsic(const Eigen::Vector3d& abc_rad);

double geodesic_angle_deg(const Eigen::Matrix3d& R);

struct PoseError {
  double rte_m = 0;             // translation error of inv(T_pred) * T_gt
  double rre_deg = 0;           // sum of |xzy Euler angles| of inv(T_pred) * T_gt
  double rre_geodesic_deg = 0;  // rotation angle of inv(T_pred) * T_gt
  bool success = false;         // rte_m < 2 and rre_deg < 5
};

struct SuccessThresholds {
  double rte_m = 2.0;
  double rre_deg = 5.0;
};

PoseError pose_error(const Pose& T_pred, const Pose& T_gt, const SuccessThresholds& thresholds = {});

// The predicted camera centre's error (m) in the true camera frame (z along the optical axis): the centre
// in the cloud frame is T^-1 (0), mapped by the true pose.
Eigen::Vector3d centre_error_cam_m(const Pose& T_pred, const Pose& T_gt);

struct MeanStd {
  double mean = 0;
  double std = 0;  // population standard deviation (numpy's default, ddof = 0), as the baselines report
};
MeanStd mean_std(const std::vector<double>& values);

// The paper's table row over all samples, failures included.
struct ErrorSummary {
  int n = 0;
  MeanStd rte_m, rre_deg, rre_geodesic_deg;
  double acc_percent = 0;  // share of successes
};
ErrorSummary summarize(const std::vector<PoseError>& errors);

}  // namespace i2p::geometry
