#include "self_similarity.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include "confidence.hpp"
#include "pose_moves.hpp"

namespace i2p::engines::geometric {

namespace {

constexpr double kMinDepthM = 3.0;        // tested points lie this far in front of the camera at least (m)
constexpr double kReachTolerances = 4.0;  // the nearest cloud point is searched this far (x tol)

}  // namespace

double axis_self_similarity(const data::RegistrationInput& in, double cloud_ground_y,
                            const geometry::Pose& T_cam_cloud, const solvers::PointIndex& cloud,
                            NormalCache& normals, const GeometricSettings& s, double stop_below) {
  const Eigen::Matrix3Xf& P = cloud.points();
  std::vector<std::pair<int, double>> view;  // (cloud index, depth in the camera)
  for (Eigen::Index j = 0; j < P.cols(); ++j) {
    if (cloud_ground_y - P(1, j) < s.band_low_m) continue;  // y down: the ground and what lies on it
    const Eigen::Vector3d p = T_cam_cloud * P.col(j).cast<double>();
    if (p.z() < kMinDepthM || p.z() > s.max_depth_m || !in.camera.project(p)) continue;  // the prior's range
    view.emplace_back(static_cast<int>(j), p.z());
  }
  std::vector<std::pair<int, double>> tested;
  for (Eigen::Index i : even_subset(static_cast<Eigen::Index>(view.size()), s.self_similar_points))
    tested.push_back(view[static_cast<size_t>(i)]);
  if (tested.empty()) return 0.0;
  const auto n = static_cast<double>(tested.size());
  // Misses a slide may have and still reach stop_below.
  const double allowed_misses = (1.0 - stop_below) * n;
  const Eigen::Vector3f axis = T_cam_cloud.rotation().transpose().col(2).cast<float>();  // R^T e_z
  double best = 0;
  for (double d : axis_slides_m(s.axis_check_min_m, s.axis_check_step_m, s.axis_check_range_m)) {
    int on = 0, missed = 0;
    for (const auto& [j, depth] : tested) {
      const double tol = s.self_similar_tolerance_m * std::max(1.0, depth / 10.0);
      const Eigen::Vector3f q = P.col(j) + static_cast<float>(d) * axis;
      const double reach = kReachTolerances * tol;
      const auto [k, d2] = cloud.nearest(q, static_cast<float>(reach * reach));
      bool lies_on = false;
      if (k >= 0) {
        const Eigen::Vector3f nk = normals.normal(k);
        lies_on = (nk.squaredNorm() > 0.5 ? std::abs(nk.dot(q - P.col(k))) : std::sqrt(d2)) <= tol;
      }
      if (lies_on) {
        ++on;
      } else if (++missed > allowed_misses) {
        break;
      }
    }
    best = std::max(best, on / n);
  }
  return best;
}

}  // namespace i2p::engines::geometric
