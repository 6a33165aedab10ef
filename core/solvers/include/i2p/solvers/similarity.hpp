// Weighted similarity alignment (Umeyama, "Least-squares estimation of transformation parameters between two
// point patterns", PAMI 1991): dst_i ~= scale * R * src_i + t, minimising sum_i w_i ||dst_i - (s R src_i + t)||^2.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "i2p/geometry/pose.hpp"

namespace i2p::solvers {

struct Similarity {
  double scale = 1.0;
  geometry::Pose rigid;  // R and t of dst = scale * R * src + t
  bool valid = false;
};

// With estimate_scale = false the scale is fixed to 1. Needs at least 3 non-collinear weighted pairs.
// `yaw_only` restricts R to rotations about the +y axis (gravity-aligned frames: camera y points down).
Similarity umeyama(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst, const Eigen::VectorXd& weights,
                   bool estimate_scale, bool yaw_only = false);

}  // namespace i2p::solvers
