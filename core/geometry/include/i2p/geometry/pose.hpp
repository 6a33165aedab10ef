// Rigid transform in 3D. A Pose named T_a_b maps points expressed in frame b into frame a:
//   p_a = T_a_b * p_b,  T_a_c = T_a_b * T_b_c,  T_b_a = T_a_b.inverse().
// Translation is in metres. The rotation is stored as a unit quaternion, so it cannot leave SO(3).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace i2p::geometry {

class Pose {
 public:
  Pose() = default;  // identity
  // Precondition: R is a rotation matrix (orthonormal, det +1) up to rounding; it is re-normalised.
  Pose(const Eigen::Matrix3d& R, const Eigen::Vector3d& t_m);
  Pose(const Eigen::Quaterniond& q, const Eigen::Vector3d& t_m);

  static Pose identity() { return {}; }
  static Pose from_translation(const Eigen::Vector3d& t_m) { return {Eigen::Quaterniond::Identity(), t_m}; }
  // From a 4x4 homogeneous matrix [R t; 0 0 0 1]. The upper-left block is projected onto SO(3).
  static Pose from_matrix(const Eigen::Matrix4d& T);
  // From a rotation vector (axis * angle, radians) and a translation in metres.
  static Pose from_axis_angle(const Eigen::Vector3d& axis_angle_rad, const Eigen::Vector3d& t_m);
  // A rotation of yaw_rad about the +y axis (the camera's vertical axis, pointing down in KITTI's camera
  // frame) followed by a translation t_m.
  static Pose from_yaw_y(double yaw_rad, const Eigen::Vector3d& t_m);

  const Eigen::Quaterniond& quaternion() const { return q_; }
  Eigen::Matrix3d rotation() const { return q_.toRotationMatrix(); }
  const Eigen::Vector3d& translation_m() const { return t_m_; }
  Eigen::Matrix4d matrix() const;
  // Rotation vector (axis * angle) with angle in [0, pi].
  Eigen::Vector3d axis_angle_rad() const;

  Pose inverse() const;
  Pose operator*(const Pose& other) const;                    // composition
  Eigen::Vector3d operator*(const Eigen::Vector3d& p) const;  // apply to a point
  // Applies the pose to every column of a 3xN float matrix.
  Eigen::Matrix3Xf apply(const Eigen::Matrix3Xf& points) const;

  bool is_approx(const Pose& other, double tol = 1e-9) const;

 private:
  Eigen::Quaterniond q_ = Eigen::Quaterniond::Identity();
  Eigen::Vector3d t_m_ = Eigen::Vector3d::Zero();
};

// Nearest rotation matrix (SVD projection onto SO(3)).
Eigen::Matrix3d project_to_so3(const Eigen::Matrix3d& M);

}  // namespace i2p::geometry
