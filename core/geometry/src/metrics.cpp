#include "i2p/geometry/metrics.hpp"

#include <algorithm>
#include <cmath>

namespace i2p::geometry {

namespace {
constexpr double kRadToDeg = 180.0 / M_PI;
}

// R = R_y(c) R_z(b) R_x(a) expands to
//   [ cc cb   -cc sb ca + sc sa    cc sb sa + sc ca ]
//   [ sb       cb ca              -cb sa            ]
//   [ -sc cb   sc sb ca + cc sa   -sc sb sa + cc ca ]
Eigen::Vector3d euler_xzy_extrinsic_rad(const Eigen::Matrix3d& R) {
  const double cb = std::hypot(R(0, 0), R(2, 0));  // |cos b| from the first column, accurate near +-pi/2
  const double b = std::atan2(R(1, 0), cb);
  if (cb > 1e-9) {
    const double a = std::atan2(-R(1, 2), R(1, 1));
    const double c = std::atan2(-R(2, 0), R(0, 0));
    return {a, b, c};
  }
  // Gimbal lock: cb = 0, only a combination of a and c is defined; take c = 0, then row 2 is [0, sa, ca].
  return {std::atan2(R(2, 1), R(2, 2)), b, 0.0};
}

Eigen::Matrix3d rotation_from_euler_xzy_extrinsic(const Eigen::Vector3d& abc) {
  return (Eigen::AngleAxisd(abc.z(), Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(abc.y(), Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(abc.x(), Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

double geodesic_angle_deg(const Eigen::Matrix3d& R) {
  return std::acos(std::clamp((R.trace() - 1.0) / 2.0, -1.0, 1.0)) * kRadToDeg;
}

Eigen::Vector3d centre_error_cam_m(const Pose& T_pred, const Pose& T_gt) {
  return T_gt * (T_pred.inverse() * Eigen::Vector3d::Zero());
}

PoseError pose_error(const Pose& T_pred, const Pose& T_gt, const SuccessThresholds& thresholds) {
  const Pose P_diff = T_pred.inverse() * T_gt;
  const Eigen::Matrix3d R = P_diff.rotation();
  PoseError e;
  e.rte_m = P_diff.translation_m().norm();
  e.rre_deg = euler_xzy_extrinsic_rad(R).cwiseAbs().sum() * kRadToDeg;
  e.rre_geodesic_deg = geodesic_angle_deg(R);
  e.success = e.rte_m < thresholds.rte_m && e.rre_deg < thresholds.rre_deg;
  return e;
}

MeanStd mean_std(const std::vector<double>& values) {
  if (values.empty()) return {};
  double sum = 0;
  for (double v : values) sum += v;
  const double mean = sum / static_cast<double>(values.size());
  double sq = 0;
  for (double v : values) sq += (v - mean) * (v - mean);
  return {mean, std::sqrt(sq / static_cast<double>(values.size()))};
}

ErrorSummary summarize(const std::vector<PoseError>& errors) {
  ErrorSummary s;
  s.n = static_cast<int>(errors.size());
  std::vector<double> rte, rre, geo;
  int ok = 0;
  for (const auto& e : errors) {
    rte.push_back(e.rte_m);
    rre.push_back(e.rre_deg);
    geo.push_back(e.rre_geodesic_deg);
    ok += e.success ? 1 : 0;
  }
  s.rte_m = mean_std(rte);
  s.rre_deg = mean_std(rre);
  s.rre_geodesic_deg = mean_std(geo);
  s.acc_percent = s.n > 0 ? 100.0 * ok / s.n : 0.0;
  return s;
}

}  // namespace i2p::geometry
