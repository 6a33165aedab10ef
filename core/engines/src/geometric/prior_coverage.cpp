#include "prior_coverage.hpp"

#include <cmath>

#include "confidence.hpp"
#include "i2p/engines/verification.hpp"
#include "surface.hpp"

namespace i2p::engines::geometric {

PriorCoverage prior_coverage(const data::RegistrationInput& in, double cloud_ground_y, const IcpResult& fit,
                             const GeometricSettings& s) {
  PriorCoverage out;
  const data::DepthPrior& prior = *in.prior;
  const int w = in.camera.width, h = in.camera.height;
  if (prior.empty() || prior.width() != w || prior.height() != h) return out;
  const geometry::Pose& T = fit.T_cam_cloud;
  const geometry::Pose T_cloud_cam = T.inverse();
  AgreementGrid grid(in.camera);
  add_structure(grid, in.cloud.xyz_m, T, cloud_ground_y);
  const bool scanner_known = in.scanner_origin_cam_m && in.scanner_top_elevation_deg;
  out.beam_known = scanner_known;
  const double tan_top = scanner_known ? std::tan(*in.scanner_top_elevation_deg * M_PI / 180.0) : 0.0;
  const auto k_at = fit_scale_at(in, fit, s);
  constexpr int kCell = kAgreementCellPx;
  int covered = 0;
  for (int row = kCell / 2; row < h; row += kCell)
    for (int col = kCell / 2; col < w; col += kCell) {
      const double d = prior.depth_m.at(col, row);
      if (!(d > 0)) continue;
      const double k = k_at(col, row), z = d / k;
      if (!(z > kAgreementMinDepthM) || z > kCoverageMaxDepthM) continue;
      const Eigen::Vector3d p_cam = in.camera.unproject({col, row}, z);
      if (!is_agreement_structure(static_cast<float>((T_cloud_cam * p_cam).y()), cloud_ground_y)) continue;
      // Above the top beam, from where the scanner sat: it saw nothing there.
      if (scanner_known && above_elevation(p_cam, *in.scanner_origin_cam_m, tan_top)) continue;
      ++out.tested;
      bool hit = false;
      for (int dr = -kCell; dr <= kCell && !hit; dr += kCell)
        for (int dc = -kCell; dc <= kCell && !hit; dc += kCell) {
          const int c = col + dc, r = row + dr;
          if (c < 0 || r < 0 || c >= w || r >= h) continue;
          const float zn = grid.nearest_m({c, r});
          hit = std::isfinite(zn) && depth_agrees(k * zn, d);
        }
      covered += hit;
    }
  out.share = out.tested ? static_cast<double>(covered) / out.tested : 0.0;
  return out;
}

}  // namespace i2p::engines::geometric
