#include "facing_agreement.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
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
  constexpr int kCell = kAgreementCellPx;
  const int cw = (w + kCell - 1) / kCell, ch = (h + kCell - 1) / kCell;
  auto cell_of = [&](int col, int row) {
    return static_cast<size_t>(row / kCell) * static_cast<size_t>(cw) + static_cast<size_t>(col / kCell);
  };
  std::vector<float> zmin(static_cast<size_t>(cw) * static_cast<size_t>(ch),
                          std::numeric_limits<float>::infinity());
  struct Hit {
    int j, col, row;
    Eigen::Vector3d p;  // camera frame (m)
  };
  std::vector<Hit> hits;
  const Eigen::Matrix3Xf& P = in.cloud.xyz_m;
  for (Eigen::Index j = 0; j < P.cols(); ++j) {
    if (P(1, j) > cloud_ground_y - kAgreementGroundBandM) continue;  // y down: the ground
    const Eigen::Vector3d p = R * P.col(j).cast<double>() + t;
    if (!(p.z() > kAgreementMinDepthM)) continue;
    const auto uv = in.camera.project(p, kAgreementMinDepthM);
    if (!uv) continue;
    const int col = static_cast<int>(std::lround(uv->x())), row = static_cast<int>(std::lround(uv->y()));
    if (col < 0 || row < 0 || col >= w || row >= h) continue;
    float& z = zmin[cell_of(col, row)];
    z = std::min(z, static_cast<float>(p.z()));
    hits.push_back({static_cast<int>(j), col, row, p});
  }
  std::vector<const Hit*> visible;
  for (const Hit& hit : hits) {
    const float front = zmin[cell_of(hit.col, hit.row)];
    if (hit.p.z() <= front + std::max(kVisibleBehindM, kVisibleBehindRel * front)) visible.push_back(&hit);
  }
  const auto k_at = fit_scale_at(in, fit, s);
  int agree = 0;
  for (Eigen::Index i : even_subset(static_cast<Eigen::Index>(visible.size()), max_points)) {
    const Hit& hit = *visible[static_cast<size_t>(i)];
    const double d =
        prior.depth_m
            .values[static_cast<size_t>(hit.row) * static_cast<size_t>(w) + static_cast<size_t>(hit.col)];
    if (!(d > 0)) continue;
    const Eigen::Vector3f n = normals.normal(hit.j);  // zero where the neighbourhood is a line
    if (n.squaredNorm() < 0.5 || std::abs((R * n.cast<double>()).z()) < kFacingMinCos) continue;
    ++out.tested;
    if (std::abs(k_at(hit.col, hit.row) * hit.p.z() - d) < std::max(kAgreeToleranceM, kAgreeToleranceRel * d))
      ++agree;
  }
  out.share = out.tested ? static_cast<double>(agree) / out.tested : 0.0;
  return out;
}

double facing_term(const FacingAgreement& f) {
  const double n = std::max(0, f.tested);
  return (f.share * n + kFacingPriorCount * kFacingPriorShare) / (n + kFacingPriorCount);
}

}  // namespace i2p::engines::geometric
