#include "start_screening.hpp"

namespace i2p::engines::geometric {

bool StartScreening::screen(const geometry::Pose& T, bool first, double margin) {
  IcpResult fit =
      refine(c_.surf, c_.screen, c_.index, c_.normals, T, c_.start_log_scale, c_.s.screen_iterations, c_.s);
  const PriorAgreement a = fit_agreement(c_.in, c_.cloud_ground_y, fit, 2000, c_.s);
  screened_.emplace_back(fit.T_cam_cloud, a.share);
  if (first || a.share > agreement_.share + margin) {
    winner_ = std::move(fit);
    agreement_ = a;
    return true;
  }
  return false;
}

bool StartScreening::quick_then_screen(const geometry::Pose& T, double threshold) {
  return quick_then_screen(T, threshold, c_.s.rescue_margin);
}

bool StartScreening::quick_then_screen(const geometry::Pose& T, double threshold, double margin) {
  const IcpResult quick =
      refine(c_.surf, c_.coarse, c_.index, c_.normals, T, winner_.log_scale, c_.s.candidate_iterations, c_.s);
  return fit_agreement(c_.in, c_.cloud_ground_y, quick, 2000, c_.s).share > threshold &&
         screen(quick.T_cam_cloud, false, margin);
}

}  // namespace i2p::engines::geometric
