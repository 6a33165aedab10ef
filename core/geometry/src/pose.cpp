#include "i2p/geometry/pose.hpp"

#include <Eigen/SVD>
#include <cmath>

namespace i2p::geometry {

Eigen::Matrix3d project_to_so3(const Eigen::Matrix3d& M) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  return svd.matrixU() * D * svd.matrixV().transpose();
}

Pose::Pose(const Eigen::Matrix3d& R, const Eigen::Vector3d& t_m)
    : q_(Eigen::Quaterniond(project_to_so3(R)).normalized()), t_m_(t_m) {}

Pose::Pose(const Eigen::Quaterniond& q, const Eigen::Vector3d& t_m) : q_(q.normalized()), t_m_(t_m) {}

Pose Pose::from_matrix(const Eigen::Matrix4d& T) {
  return {Eigen::Matrix3d(T.topLeftCorner<3, 3>()), Eigen::Vector3d(T.topRightCorner<3, 1>())};
}

Pose Pose::from_axis_angle(const Eigen::Vector3d& axis_angle_rad, const Eigen::Vector3d& t_m) {
  const double angle = axis_angle_rad.norm();
  if (angle < 1e-15) return {Eigen::Quaterniond::Identity(), t_m};
  return {Eigen::Quaterniond(Eigen::AngleAxisd(angle, axis_angle_rad / angle)), t_m};
}

Pose Pose::from_yaw_y(double yaw_rad, const Eigen::Vector3d& t_m) {
  return {Eigen::Quaterniond(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitY())), t_m};
}

Eigen::Matrix4d Pose::matrix() const {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = rotation();
  T.topRightCorner<3, 1>() = t_m_;
  return T;
}

Eigen::Vector3d Pose::axis_angle_rad() const {
  Eigen::AngleAxisd aa(q_);
  double angle = aa.angle();
  Eigen::Vector3d axis = aa.axis();
  if (angle > M_PI) {  // AngleAxis may return (2pi - a) about -axis
    angle = 2.0 * M_PI - angle;
    axis = -axis;
  }
  return axis * angle;
}

Pose Pose::inverse() const {
  const Eigen::Quaterniond qi = q_.conjugate();
  return {qi, -(qi * t_m_)};
}

Pose Pose::operator*(const Pose& other) const { return {q_ * other.q_, q_ * other.t_m_ + t_m_}; }

Eigen::Vector3d Pose::operator*(const Eigen::Vector3d& p) const { return q_ * p + t_m_; }

Eigen::Matrix3Xf Pose::apply(const Eigen::Matrix3Xf& points) const {
  const Eigen::Matrix3f R = rotation().cast<float>();
  const Eigen::Vector3f t = t_m_.cast<float>();
  return (R * points).colwise() + t;
}

bool Pose::is_approx(const Pose& other, double tol) const {
  return (matrix() - other.matrix()).cwiseAbs().maxCoeff() <= tol;
}

}  // namespace i2p::geometry
