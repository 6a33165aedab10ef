// The geometric engine's refinement (private to the engine): Gauss-Newton on point-to-plane residuals between
// the lifted surface and the LiDAR cloud with the prior's error model, estimating the pose with the prior's
// global scale and scale field, optionally with the projective terms.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <vector>

#include "i2p/engines/geometric_engine.hpp"
#include "i2p/geometry/pose.hpp"
#include "i2p/solvers/point_index.hpp"
#include "projective_terms.hpp"
#include "surface.hpp"

namespace i2p::engines::geometric {

struct IcpResult {
  geometry::Pose T_cam_cloud;
  // [s_0, s_1..s_M]: prior depth = k * true depth with log k = s_0 + sum_j b_j s_j (empty: k = 1).
  Eigen::VectorXd log_scale;
  double fitness = 0;
  int iterations = 0;
  // Variance inflation of the heading in the last step's normal equations: (H^-1)_yy H_yy with the field's
  // priors, i.e. how much the other unknowns (above all the scale field) can absorb a turn about the camera's
  // y axis. 1: the heading is independent of them; a facade seen head-on reaches tens
  // (docs/geometric-engine.md).
  double yaw_vif = 1;
};

// Unit normals of LiDAR points by PCA of their `neighbours` nearest points, computed on first use. A point
// whose neighbourhood is a line (middle eigenvalue below min_ratio x the largest: a single scan ring, common
// beyond ~20 m where rings lie further apart than the points along them) has no defined normal: normal()
// returns zero and the refinement skips it. Not thread-safe (one per registration).
class NormalCache {
 public:
  NormalCache(const solvers::PointIndex& index, int neighbours, double min_ratio)
      : index_(index),
        neighbours_(std::max(3, neighbours)),
        min_ratio_(static_cast<float>(min_ratio)),
        normals_(3, index.points().cols()),
        done_(static_cast<size_t>(index.points().cols()), 0) {}
  // The unit normal of cloud point j in the cloud frame, or zero.
  Eigen::Vector3f normal(int j);

 private:
  const solvers::PointIndex& index_;
  int neighbours_;
  float min_ratio_;
  Eigen::Matrix3Xf normals_;
  std::vector<char> done_;
};

// Refinement by Gauss-Newton on point-to-plane residuals with the prior's error model. A surface point
// x = D(u) d~ (camera frame) is metric up to the prior's global scale k: a = x / k. Its nearest LiDAR point y
// (normal n, both in the cloud frame) predicts p = R y + t in the camera frame, and
//   r = n_cam . (a - p),   var(r) = (sigma_rel |a| (n_cam . d))^2 + sigma_0^2,
// i.e. the prior errs along its ray d (monocular depth error grows with depth), little across it.
// Unknowns: T_cam_cloud (left perturbation [w, v]) and s = log k; Jacobians J_w = n x a, J_v = -n, J_s = -n .
// a. Residuals are Huber-weighted in units of their sigma and gated at gate_sigma (and at a shrinking metric
// gate). `subset`: the surface points used; `log_scale0`: the start's scale unknowns when it has as many as
// this refinement estimates (else zeros); at most `iterations` steps.
// The variance inflation of unknown i in symmetric normal equations H: (H^-1)_ii H_ii (with 1e-9 added to
// the diagonal), 1 when it is independent of every other unknown. IcpResult::yaw_vif (i = 1) and the scale
// hold's test (i = kGlobalScale) read it.
double variance_inflation(Eigen::MatrixXd H, int i);

IcpResult refine(const Surface& surf, const std::vector<Eigen::Index>& subset,
                 const solvers::PointIndex& cloud, NormalCache& normals, const geometry::Pose& T0,
                 const Eigen::VectorXd& log_scale0, int iterations, const GeometricSettings& s,
                 ProjectiveTerms* projective = nullptr);

}  // namespace i2p::engines::geometric
