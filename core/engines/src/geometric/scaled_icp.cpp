#include "scaled_icp.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>

namespace i2p::engines::geometric {

Eigen::Vector3f NormalCache::normal(int j) {
  if (!done_[static_cast<size_t>(j)]) {
    const auto nn = index_.nearest_k(index_.points().col(j), neighbours_);
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (int k : nn) mean += index_.points().col(k).cast<double>();
    mean /= static_cast<double>(nn.size());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (int k : nn) {
      const Eigen::Vector3d d = index_.points().col(k).cast<double>() - mean;
      cov += d * d.transpose();
    }
    // The closed-form 3x3 solver (in double): the same normals as the iterative one at a fraction of its
    // cost.
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
    es.computeDirect(cov);
    normals_.col(j) = es.eigenvectors().col(0).cast<float>();
    if (es.eigenvalues()[1] < min_ratio_ * es.eigenvalues()[2]) normals_.col(j).setZero();  // ascending order
    done_[static_cast<size_t>(j)] = 1;
  }
  return normals_.col(j);
}

double variance_inflation(Eigen::MatrixXd H, int i) {
  H.diagonal().array() += 1e-9;
  Eigen::VectorXd e = Eigen::VectorXd::Zero(H.rows());
  e[i] = 1;
  return H.ldlt().solve(e)[i] * H(i, i);
}

IcpResult refine(const Surface& surf, const std::vector<Eigen::Index>& subset,
                 const solvers::PointIndex& cloud, NormalCache& normals, const geometry::Pose& T0,
                 const Eigen::VectorXd& log_scale0, int iterations, const GeometricSettings& s,
                 ProjectiveTerms* projective) {
  // Scale unknowns: none, s_0, or s_0 and the field's nodes.
  const int scale_terms = s.estimate_scale ? 1 + surf.field_nodes : 0;
  IcpResult res{T0, Eigen::VectorXd::Zero(scale_terms), 0, 0};
  if (log_scale0.size() == scale_terms) res.log_scale = log_scale0;
  const int P = kPoseParams + scale_terms;
  const double field_var = s.scale_field_log_std * s.scale_field_log_std;
  // Neighbouring node pairs of the field (its layout only; the image size does not matter here).
  const auto field_pairs = surf.field_nodes > 0
                               ? ScaleGrid(s.scale_grid_cols, s.scale_grid_rows, 2, 2).edges()
                               : std::vector<std::pair<int, int>>{};
  Eigen::MatrixXd H_last;  // the last step's normal equations, undamped
  // Each subset point's match in the previous step (-1: none), the seed of its next search (same answers,
  // fewer tree cells visited: the pose moves little between steps).
  std::vector<int> match(subset.size(), -1);
  for (int it = 0; it < iterations; ++it) {
    const double frac = iterations > 1 ? static_cast<double>(it) / (iterations - 1) : 1.0;
    const double gate = s.icp_gate_start_m * std::pow(s.icp_gate_end_m / s.icp_gate_start_m, frac);
    const geometry::Pose Tinv = res.T_cam_cloud.inverse();
    const Eigen::Matrix3d R = res.T_cam_cloud.rotation();
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(P, P);
    Eigen::VectorXd g = Eigen::VectorXd::Zero(P);
    int used = 0;
    for (size_t m = 0; m < subset.size(); ++m) {
      const Eigen::Index k = subset[m];
      const Eigen::Vector3d x = surf.points.col(k).cast<double>();
      const Eigen::Vector3d a = x * std::exp(-log_scale_of(surf, res.log_scale, k));
      const Eigen::Vector3d q = Tinv * a;
      const double max_dist = gate * std::max(1.0, a.norm() / 10.0);
      const int j = cloud.nearest(q.cast<float>(), static_cast<float>(max_dist * max_dist), match[m]).first;
      if (j < 0) continue;  // nothing within the gate
      match[m] = j;
      const Eigen::Vector3d n = R * normals.normal(j).cast<double>();
      if (n.squaredNorm() < 0.5) continue;  // no defined normal (NormalCache)
      const Eigen::Vector3d p = res.T_cam_cloud * cloud.points().col(j).cast<double>();
      const double r = n.dot(a - p);
      const double along = s.prior_sigma_rel * a.norm() * n.dot(a.normalized());
      const double sigma = std::sqrt(along * along + s.prior_sigma0_m * s.prior_sigma0_m);
      const double z = std::abs(r) / sigma;
      if (z > s.gate_sigma) continue;
      const double w = surf.weights[k] / (sigma * sigma) * (z < s.huber_sigma ? 1.0 : s.huber_sigma / z);
      Eigen::Matrix<double, 6, 1> Jp;
      Jp << n.cross(a), -n;
      // Scale Jacobians are sparse: d r / d s_m = -(n . a) b_m (b_0 = 1).
      add_residual(H, g, Jp, r, w, scale_terms, -n.dot(a),
                   surf.field_nodes > 0 ? &surf.taps[static_cast<size_t>(k)] : nullptr);
      ++used;
    }
    if (projective) {
      if (it % 3 == 0) projective->select(cloud.points(), res.T_cam_cloud);
      projective->accumulate_edges(res.T_cam_cloud, H, g);
      if (s.depth_term_weight > 0)
        projective->accumulate_depth(res.T_cam_cloud, res.log_scale, scale_terms, H, g);
    }
    res.iterations = it + 1;
    if (used < 20) break;
    H.bottomLeftCorner(scale_terms, 6) = H.topRightCorner(6, scale_terms).transpose();
    // The field's nodes: a zero-mean Gaussian prior (scale_field_log_std) and a smoothness prior between
    // neighbours (the same std), so that nodes without points stay put.
    if (surf.field_nodes > 0 && scale_terms > 0) {
      for (int j = 0; j < surf.field_nodes; ++j) {
        const int i = kGlobalScale + 1 + j;
        H(i, i) += 1.0 / field_var;
        g[i] += res.log_scale[1 + j] / field_var;
      }
      for (const auto& [a_, b_] : field_pairs) {
        const int i = kGlobalScale + 1 + a_, k2 = kGlobalScale + 1 + b_;
        const double d = res.log_scale[1 + a_] - res.log_scale[1 + b_];
        H(i, i) += 1.0 / field_var;
        H(k2, k2) += 1.0 / field_var;
        H(i, k2) -= 1.0 / field_var;
        H(k2, i) -= 1.0 / field_var;
        g[i] += d / field_var;
        g[k2] -= d / field_var;
      }
    }
    // Where s_0 is confounded with the pose (GeometricSettings::scale_hold_vif), a prior about the metric
    // scale.
    if (!projective && s.scale_hold_vif > 0 && s.scale_hold_log_std > 0 && scale_terms > 0 &&
        variance_inflation(H, kGlobalScale) > s.scale_hold_vif) {
      const double w = 1.0 / (s.scale_hold_log_std * s.scale_hold_log_std);
      H(kGlobalScale, kGlobalScale) += w;
      g[kGlobalScale] += w * res.log_scale[0];
    }
    H_last = H;                                                             // for IcpResult::yaw_vif
    H.diagonal() += 1e-6 * Eigen::VectorXd::Ones(P) + 1e-3 * H.diagonal();  // Levenberg damping
    const Eigen::VectorXd dx = -H.ldlt().solve(g);
    if (!dx.allFinite()) break;
    const geometry::Pose dT = geometry::Pose::from_axis_angle(dx.head<3>(), dx.segment<3>(3));
    res.T_cam_cloud = dT * res.T_cam_cloud;
    if (scale_terms > 0) {
      res.log_scale += dx.tail(scale_terms);
      res.log_scale[0] = std::clamp(res.log_scale[0], std::log(s.min_scale), std::log(s.max_scale));
    }
    if (dx.head<6>().norm() < 1e-6) break;
  }
  // dx's rotation is left-multiplied, so unknown 1 is the yaw about the camera's y axis.
  if (H_last.size() > 0) res.yaw_vif = variance_inflation(H_last, 1);
  // Fitness: share of the subset's structure points (the ground fits anywhere) within inlier_m of the cloud
  // (the tolerance grows with depth beyond 10 m, as the prior's error does).
  const geometry::Pose Tinv = res.T_cam_cloud.inverse();
  int inliers = 0, counted = 0;
  for (size_t m = 0; m < subset.size(); ++m) {
    const Eigen::Index k = subset[m];
    if (!surf.structure[static_cast<size_t>(k)]) continue;
    const Eigen::Vector3d a =
        surf.points.col(k).cast<double>() * std::exp(-log_scale_of(surf, res.log_scale, k));
    const double tol = s.inlier_m * std::max(1.0, a.norm() / 10.0);
    ++counted;
    if (cloud.any_within((Tinv * a).cast<float>(), static_cast<float>(tol * tol), match[m])) ++inliers;
  }
  res.fitness = counted == 0 ? 0.0 : static_cast<double>(inliers) / counted;
  return res;
}

}  // namespace i2p::engines::geometric
