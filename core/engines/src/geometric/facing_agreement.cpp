#include "facing_agreement.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include "confidence.hpp"
#include "i2p/engines/verification.hpp"
#include "pose_moves.hpp"

namespace i2p::engines::geometric {

FacingAgreement facing_agreement(const data::RegistrationInput& in, double cloud_ground_y,
                                 const IcpResult& fit, NormalCache& normals, int max_points,
                                 const GeometricSettings& s) {
  FacingAgreement out;
  const data::DepthPrior& prior = *in.prior;
  const int w = in.camera.width, h = in.camera.height;
  if (prior.empty() || prior.width() != w || prior.height() != h) return out;
  const Eigen::Matrix3d R = fit.T_cam_cloud.rotation();
  AgreementGrid grid(in.camera);
  struct Hit {
    Eigen::Index j;
    AgreementGrid::Pixel px;
    Eigen::Vector3d p;  // camera frame (m)
  };
  std::vector<Hit> hits;
  add_structure(grid, in.cloud.xyz_m, fit.T_cam_cloud, cloud_ground_y,
                [&](Eigen::Index j, AgreementGrid::Pixel px, const Eigen::Vector3d& p) {
                  hits.push_back({j, px, p});
                });
  std::vector<const Hit*> visible;
  for (const Hit& hit : hits)
    if (grid.visible(hit.px, static_cast<float>(hit.p.z()))) visible.push_back(&hit);
  const auto k_at = fit_scale_at(in, fit, s);
  int agree = 0;
  for (Eigen::Index i : even_subset(static_cast<Eigen::Index>(visible.size()), max_points)) {
    const Hit& hit = *visible[static_cast<size_t>(i)];
    const double d = prior.depth_m.at(hit.px.col, hit.px.row);
    if (!(d > 0)) continue;
    const Eigen::Vector3f n =
        normals.normal(static_cast<int>(hit.j));  // zero where the neighbourhood is a line
    if (n.squaredNorm() < 0.5 || std::abs((R * n.cast<double>()).z()) < kFacingMinCos) continue;
    ++out.tested;
    if (depth_agrees(k_at(hit.px.col, hit.px.row) * hit.p.z(), d)) ++agree;
  }
  out.share = out.tested ? static_cast<double>(agree) / out.tested : 0.0;
  return out;
}

double facing_term(const FacingAgreement& f) {
  const double n = std::max(0, f.tested);
  return (f.share * n + kFacingPriorCount * kFacingPriorShare) / (n + kFacingPriorCount);
}

}  // namespace i2p::engines::geometric
