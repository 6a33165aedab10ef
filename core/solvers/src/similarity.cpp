#include "i2p/solvers/similarity.hpp"

#include <Eigen/SVD>
#include <cmath>

namespace i2p::solvers {

Similarity umeyama(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst, const Eigen::VectorXd& w, bool estimate_scale,
                   bool yaw_only) {
  Similarity out;
  const double wsum = w.sum();
  if (src.cols() < 3 || !(wsum > 0)) return out;
  const Eigen::Vector3d mu_s = (src * w) / wsum, mu_d = (dst * w) / wsum;
  const Eigen::Matrix3Xd cs = src.colwise() - mu_s, cd = dst.colwise() - mu_d;
  const Eigen::Matrix3d cov = (cd * w.asDiagonal() * cs.transpose()) / wsum;  // Sigma_xy of Umeyama's Eq. (38)
  const double var_s = (cs.array().square().colwise().sum().transpose() * w.array()).sum() / wsum;
  if (!(var_s > 1e-12)) return out;
  Eigen::Matrix3d R;
  double trace_ds = 0;
  if (yaw_only) {
    // Rotation about y by a: maximise trace(R^T cov) = cos a (cov_xx + cov_zz) + sin a (cov_xz - cov_zx).
    const double a = std::atan2(cov(0, 2) - cov(2, 0), cov(0, 0) + cov(2, 2));
    R = Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix();
    trace_ds = (R.transpose() * cov).trace();
  } else {
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
    if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0) S(2, 2) = -1;  // Eq. (39)-(40)
    R = svd.matrixU() * S * svd.matrixV().transpose();
    trace_ds = (svd.singularValues().asDiagonal() * S).trace();
  }
  out.scale = estimate_scale ? trace_ds / var_s : 1.0;  // Eq. (42)
  const Eigen::Vector3d t = mu_d - out.scale * R * mu_s;  // Eq. (41)
  out.rigid = geometry::Pose(R, t);
  out.valid = std::isfinite(out.scale) && out.scale > 0;
  return out;
}

}  // namespace i2p::solvers
