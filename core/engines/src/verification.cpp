#include "i2p/engines/verification.hpp"

#include <algorithm>
#include <cmath>

#include "i2p/engines/surface_lifting.hpp"

namespace i2p::engines {

PriorAgreement prior_agreement(const data::RegistrationInput& input, const geometry::Pose& T_cam_cloud, int max_points,
                               double prior_scale) {
  return prior_agreement(input, T_cam_cloud, max_points, [prior_scale](int, int) { return prior_scale; });
}

PriorAgreement prior_agreement(const data::RegistrationInput& input, const geometry::Pose& T_cam_cloud, int max_points,
                               const std::function<double(int col, int row)>& prior_scale_at) {
  PriorAgreement out;
  const auto& prior = input.prior;
  if (prior.empty() || prior.width() != input.camera.width || prior.height() != input.camera.height || input.cloud.size() == 0)
    return out;
  const Eigen::Index n = input.cloud.size();
  const Eigen::Index stride = std::max<Eigen::Index>(1, n / std::max(1, max_points));
  const Eigen::Matrix3d R = T_cam_cloud.rotation();
  const Eigen::Vector3d t = T_cam_cloud.translation_m();
  // Ground points agree with the prior's ground under any yaw and ground-plane shift: only structure counts.
  const double ground_y = ground_height_y(input.cloud.xyz_m);
  int agree = 0;
  for (Eigen::Index i = 0; i < n; i += stride) {
    if (input.cloud.xyz_m(1, i) > ground_y - 0.3) continue;
    const Eigen::Vector3d p = R * input.cloud.xyz_m.col(i).cast<double>() + t;
    auto uv = input.camera.project(p, 0.5);
    if (!uv) continue;
    const int col = static_cast<int>(std::lround((*uv).x())), row = static_cast<int>(std::lround((*uv).y()));
    if (col < 0 || row < 0 || col >= prior.width() || row >= prior.height()) continue;
    const double d = prior.depth_m.values[static_cast<size_t>(row) * static_cast<size_t>(prior.width()) + static_cast<size_t>(col)];
    if (!(d > 0)) continue;
    ++out.tested;
    if (std::abs(prior_scale_at(col, row) * p.z() - d) < std::max(0.5, 0.1 * d)) ++agree;
  }
  out.share = out.tested ? static_cast<double>(agree) / out.tested : 0.0;
  return out;
}

}  // namespace i2p::engines
