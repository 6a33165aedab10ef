#include "i2p/engines/verification.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "i2p/engines/surface_lifting.hpp"

namespace i2p::engines {

PriorAgreement prior_agreement(const data::RegistrationInput& input, const geometry::Pose& T_cam_cloud,
                               int max_points, double prior_scale, std::optional<double> cloud_ground_y_m) {
  return prior_agreement(
      input, T_cam_cloud, max_points, [prior_scale](int, int) { return prior_scale; }, cloud_ground_y_m);
}

PriorAgreement prior_agreement(const data::RegistrationInput& input, const geometry::Pose& T_cam_cloud,
                               int max_points, const std::function<double(int col, int row)>& prior_scale_at,
                               std::optional<double> cloud_ground_y_m) {
  return prior_agreement_slid(input, T_cam_cloud, {0.0}, max_points, prior_scale_at, cloud_ground_y_m)
      .front();
}

std::vector<PriorAgreement> prior_agreement_slid(
    const data::RegistrationInput& input, const geometry::Pose& T_cam_cloud,
    const std::vector<double>& slides_m, int max_points,
    const std::function<double(int col, int row)>& prior_scale_at, std::optional<double> cloud_ground_y_m,
    int max_projected) {
  std::vector<PriorAgreement> out(slides_m.size());
  const data::DepthPrior& prior = *input.prior;
  if (prior.empty() || prior.width() != input.camera.width || prior.height() != input.camera.height ||
      input.cloud.size() == 0)
    return out;
  const Eigen::Index n = input.cloud.size();
  const Eigen::Matrix3d R = T_cam_cloud.rotation();
  const Eigen::Vector3d t = T_cam_cloud.translation_m();
  // Ground points agree with the prior's ground under any yaw and ground-plane shift: only structure counts.
  const double ground_y = cloud_ground_y_m ? *cloud_ground_y_m : ground_height_y(input.cloud.xyz_m);
  // Only the visible surface is compared: the cloud's nearest point per kCell x kCell pixel cell (a
  // z-buffer), and the points within max(0.3 m, 3 %) behind it. A LiDAR sees through foliage and fences and
  // round corners that the camera does not; those points are not evidence against a pose.
  constexpr int kCell = kAgreementCellPx;
  const int cw = (prior.width() + kCell - 1) / kCell, ch = (prior.height() + kCell - 1) / kCell;
  std::vector<float> zmin(static_cast<size_t>(cw) * ch);
  struct Hit {
    int col, row;
    float z;
  };
  std::vector<Hit> hits;
  hits.reserve(static_cast<size_t>(n / 4));
  // One pose's figure: for_each_point(visit) calls visit(p) with every structure point p in the camera frame.
  auto measure = [&](auto&& for_each_point, double dz) {
    std::fill(zmin.begin(), zmin.end(), std::numeric_limits<float>::infinity());
    hits.clear();
    for_each_point([&](const Eigen::Vector3d& p0) {
      const Eigen::Vector3d p(p0.x(), p0.y(), p0.z() - dz);
      if (!(p.z() > kAgreementMinDepthM)) return;  // behind the camera (project's own test, without the call)
      auto uv = input.camera.project(p, kAgreementMinDepthM);
      if (!uv) return;
      const int col = static_cast<int>(std::lround((*uv).x())),
                row = static_cast<int>(std::lround((*uv).y()));
      if (col < 0 || row < 0 || col >= prior.width() || row >= prior.height()) return;
      const size_t cell = static_cast<size_t>(row / kCell) * cw + static_cast<size_t>(col / kCell);
      zmin[cell] = std::min(zmin[cell], static_cast<float>(p.z()));
      hits.push_back({col, row, static_cast<float>(p.z())});
    });
    const size_t stride = std::max<size_t>(1, hits.size() / static_cast<size_t>(std::max(1, max_points)));
    int agree = 0;
    PriorAgreement o;
    for (size_t k = 0; k < hits.size(); k += stride) {
      const Hit& h = hits[k];
      const float front = zmin[static_cast<size_t>(h.row / kCell) * cw + static_cast<size_t>(h.col / kCell)];
      if (h.z > front + std::max(kVisibleBehindM, kVisibleBehindRel * front)) continue;  // hidden
      const double d = prior.depth_m.values[static_cast<size_t>(h.row) * static_cast<size_t>(prior.width()) +
                                            static_cast<size_t>(h.col)];
      if (!(d > 0)) continue;
      ++o.tested;
      if (std::abs(prior_scale_at(h.col, h.row) * h.z - d) <
          std::max(kAgreeToleranceM, kAgreeToleranceRel * d))
        ++agree;
    }
    o.share = o.tested ? static_cast<double>(agree) / o.tested : 0.0;
    return o;
  };
  auto is_structure = [&](Eigen::Index i) {
    return input.cloud.xyz_m(1, i) <= ground_y - kAgreementGroundBandM;
  };
  if (slides_m.size() == 1 && max_projected <= 0) {  // one pose: transform the points as they are visited
    out[0] = measure(
        [&](auto&& visit) {
          for (Eigen::Index i = 0; i < n; ++i)
            if (is_structure(i)) visit(R * input.cloud.xyz_m.col(i).cast<double>() + t);
        },
        slides_m[0]);
    return out;
  }
  std::vector<Eigen::Vector3d> structure;  // the cloud's structure points in the camera frame, once
  structure.reserve(static_cast<size_t>(n / 2));
  for (Eigen::Index i = 0; i < n; ++i)
    if (is_structure(i)) structure.push_back(R * input.cloud.xyz_m.col(i).cast<double>() + t);
  if (max_projected > 0 && structure.size() > static_cast<size_t>(max_projected)) {
    const size_t every = (structure.size() + max_projected - 1) / static_cast<size_t>(max_projected);
    size_t kept = 0;
    for (size_t i = 0; i < structure.size(); i += every) structure[kept++] = structure[i];
    structure.resize(kept);
  }
  for (size_t k = 0; k < slides_m.size(); ++k)
    out[k] = measure(
        [&](auto&& visit) {
          for (const Eigen::Vector3d& p : structure) visit(p);
        },
        slides_m[k]);
  return out;
}

}  // namespace i2p::engines
