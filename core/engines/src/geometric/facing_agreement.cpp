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
  const Eigen::Vector3d t = fit.T_cam_cloud.translation_m();
  AgreementGrid grid(in.camera);
  struct Hit {
    int j;
    AgreementGrid::Pixel px;
    Eigen::Vector3d p;  // camera frame (m)
  };
  std::vector<Hit> hits;
  const Eigen::Matrix3Xf& P = in.cloud.xyz_m;
  for (Eigen::Index j = 0; j < P.cols(); ++j) {
    if (!is_agreement_structure(P(1, j), cloud_ground_y)) continue;
    const Eigen::Vector3d p = R * P.col(j).cast<double>() + t;
    const auto px = grid.pixel(p);
    if (!px) continue;
    grid.add(*px, static_cast<float>(p.z()));
    hits.push_back({static_cast<int>(j), *px, p});
  }
  std::vector<const Hit*> visible;
  for (const Hit& hit : hits)
    if (grid.visible(hit.px, static_cast<float>(hit.p.z()))) visible.push_back(&hit);
  const auto k_at = fit_scale_at(in, fit, s);
  int agree = 0;
  for (Eigen::Index i : even_subset(static_cast<Eigen::Index>(visible.size()), max_points)) {
    const Hit& hit = *visible[static_cast<size_t>(i)];
    const double d = prior.depth_m.values[static_cast<size_t>(hit.px.row) * static_cast<size_t>(w) +
                                          static_cast<size_t>(hit.px.col)];
    if (!(d > 0)) continue;
    const Eigen::Vector3f n = normals.normal(hit.j);  // zero where the neighbourhood is a line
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
