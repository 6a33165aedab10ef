#include "confidence.hpp"

#include <algorithm>
#include <cmath>
#include <iterator>

#include "pose_moves.hpp"

namespace i2p::engines::geometric {

PriorAgreement fit_agreement(const data::RegistrationInput& in, double cloud_ground_y, const IcpResult& fit,
                             int max_points, const GeometricSettings& s) {
  return fit_agreement_slid(in, cloud_ground_y, fit, {0.0}, max_points, s).front();
}

std::function<double(int, int)> fit_scale_at(const data::RegistrationInput& in, const IcpResult& fit,
                                             const GeometricSettings& s) {
  if (fit.log_scale.size() == 0) return [](int, int) { return 1.0; };
  const double k0 = std::exp(fit.log_scale[0]);
  if (!s.agreement_uses_field || fit.log_scale.size() == 1) return [k0](int, int) { return k0; };
  const ScaleGrid grid(s.scale_grid_cols, s.scale_grid_rows, in.camera.width, in.camera.height);
  if (fit.log_scale.size() != 1 + grid.nodes()) return [k0](int, int) { return k0; };
  return [grid, log_scale = fit.log_scale](int col, int row) {
    return std::exp(field_log_scale(log_scale, grid.taps(col, row)));
  };
}

std::vector<PriorAgreement> fit_agreement_slid(const data::RegistrationInput& in, double cloud_ground_y,
                                               const IcpResult& fit, const std::vector<double>& slides_m,
                                               int max_points, const GeometricSettings& s,
                                               int max_projected) {
  return prior_agreement_slid(in, fit.T_cam_cloud, slides_m, max_points, fit_scale_at(in, fit, s),
                              cloud_ground_y, max_projected);
}

bool flag_says_confident(const data::RegistrationInput& in, double cloud_ground_y, const IcpResult& fit,
                         double share, const std::vector<std::pair<geometry::Pose, double>>& screened,
                         const GeometricSettings& s, double margin,
                         std::vector<std::pair<std::string, double>>* features) {
  // A near tie: the best distinct pose among the screened starts (at the screening's 2000 points).
  double rival = 0;
  for (const auto& [T, a] : screened) {
    const auto e = geometry::pose_error(T, fit.T_cam_cloud);
    if (e.rte_m >= 2.0 || e.rre_geodesic_deg >= 4.0) rival = std::max(rival, a);
  }
  // The agreement's peak: the pose turned about the camera's y axis and slid along its optical axis, with the
  // same scale field (no refinement). Each of those terms is a piecewise-linear function of u = x / share
  // with x in [0, 1]; where the terms not yet computed cannot move the score across 0, they are skipped (the
  // flag is the same, ~2 ms less).
  const double log_yaw_vif = std::log(std::max(1.0, fit.yaw_vif));
  // z < -margin <=> z + margin < 0: the margin joins the bias.
  const double known = s.flag_bias + margin + s.flag_w_agreement * share + s.flag_w_rival * rival / share +
                       s.flag_w_fitness * fit.fitness + s.flag_w_log_yaw_vif * log_yaw_vif;
  auto turned_term = [&](double u) { return s.flag_w_turned * u; };
  auto slid_term = [&](double u) {
    return s.flag_w_slid * u + s.flag_w_slid_excess * std::max(0.0, u - s.flag_slid_knot);
  };
  // The range of a term over u in [0, 1 / share]: its ends and its knot.
  const double u_max = 1.0 / share;
  auto range = [&](const auto& term) {
    const double at[] = {term(0.0), term(u_max), term(std::clamp(s.flag_slid_knot, 0.0, u_max))};
    return std::pair{*std::min_element(std::begin(at), std::end(at)),
                     *std::max_element(std::begin(at), std::end(at))};
  };
  const auto [turned_lo, turned_hi] = range(turned_term);
  const auto [slid_lo, slid_hi] = range(slid_term);
  auto decided = [](double lo, double hi) { return hi < -1e-9 || lo > 1e-9; };
  auto agreement_at = [&](const geometry::Pose& T) {
    return fit_agreement(in, cloud_ground_y, IcpResult{T, fit.log_scale}, kFinalAgreementPoints, s).share;
  };
  // The higher agreement of each pair: turned by -+flag_turn_deg, slid by -+flag_slide_m.
  auto best_turned = [&] {
    double best = 0;
    for (double sign : {-1.0, 1.0})
      best = std::max(best, agreement_at(turned_about_camera(fit.T_cam_cloud, sign * s.flag_turn_deg)));
    return best;
  };
  auto best_slid = [&] {
    double best = 0;
    for (double sign : {-1.0, 1.0})
      best = std::max(best, agreement_at(slid_along_axis(fit.T_cam_cloud, sign * s.flag_slide_m)));
    return best;
  };
  if (features) {
    const double turned = best_turned(), slid = best_slid();
    features->insert(features->end(), {{"flag_agreement", share},
                                       {"flag_turned", turned},
                                       {"flag_slid", slid},
                                       {"flag_rival", rival},
                                       {"flag_fitness", fit.fitness},
                                       {"flag_log_yaw_vif", log_yaw_vif}});
    return share >= s.flag_min_agreement && known + turned_term(turned / share) + slid_term(slid / share) < 0;
  }
  if (share < s.flag_min_agreement) return false;
  if (decided(known + turned_lo + slid_lo, known + turned_hi + slid_hi))
    return known + turned_lo + slid_lo < 0;
  const double with_turned = known + (s.flag_w_turned != 0 ? turned_term(best_turned() / share) : 0.0);
  if (decided(with_turned + slid_lo, with_turned + slid_hi)) return with_turned + slid_lo < 0;
  const bool slid_counts = s.flag_w_slid != 0 || s.flag_w_slid_excess != 0;
  return with_turned + (slid_counts ? slid_term(best_slid() / share) : 0.0) < 0;
}

std::vector<double> axis_slides_m(double min_m, double step_m, double range_m) {
  std::vector<double> slides;
  if (range_m <= 0 || step_m <= 0) return slides;
  for (double d = std::max(step_m, min_m); d <= range_m + 1e-9; d += step_m)
    slides.insert(slides.end(), {d, -d});
  return slides;
}

AxisProfile axis_profile(const data::RegistrationInput& in, double cloud_ground_y, const IcpResult& fit,
                         double min_m, double step_m, double range_m, int max_points, int max_projected,
                         const GeometricSettings& s) {
  AxisProfile p;
  if (range_m <= 0 || step_m <= 0) return p;
  p.slides_m = {0.0};  // the pose itself, measured alike
  const std::vector<double> slides = axis_slides_m(min_m, step_m, range_m);
  p.slides_m.insert(p.slides_m.end(), slides.begin(), slides.end());
  for (const PriorAgreement& a :
       fit_agreement_slid(in, cloud_ground_y, fit, p.slides_m, max_points, s, max_projected))
    p.shares.push_back(a.share);
  return p;
}

std::vector<double> profile_maxima_above(const AxisProfile& p, double gain, int count) {
  // slides_m is 0, +d1, -d1, +d2, -d2, ..: along the axis, index i >= 1 lies between i - 2 (0 for the
  // innermost pair) and i + 2.
  const auto n = static_cast<long>(p.shares.size());
  auto share = [&](long i) { return i >= 0 && i < n ? p.shares[static_cast<size_t>(i)] : 0.0; };
  std::vector<std::pair<double, double>> maxima;  // (share, slide)
  for (long i = 1; i < n; ++i) {
    const double a = share(i);
    if (a >= share(0) + gain && a >= share(i <= 2 ? 0 : i - 2) && a >= share(i + 2))
      maxima.emplace_back(a, p.slides_m[static_cast<size_t>(i)]);
  }
  std::sort(maxima.begin(), maxima.end(), std::greater<>());
  std::vector<double> slides;
  for (size_t k = 0; k < maxima.size() && static_cast<int>(k) < count; ++k)
    slides.push_back(maxima[k].second);
  return slides;
}

bool ambiguous_along_axis(const data::RegistrationInput& in, double cloud_ground_y, const IcpResult& fit,
                          const GeometricSettings& s) {
  const AxisProfile p = axis_profile(in, cloud_ground_y, fit, s.axis_check_min_m, s.axis_check_step_m,
                                     s.axis_check_range_m, s.axis_check_points, s.axis_check_projected, s);
  if (p.shares.size() < 2) return false;
  return std::any_of(p.shares.begin() + 1, p.shares.end(),
                     [&](double a) { return a >= p.shares[0] - s.axis_check_margin; });
}

}  // namespace i2p::engines::geometric
