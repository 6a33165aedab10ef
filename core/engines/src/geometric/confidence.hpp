// The geometric engine's confidence model (private to the engine): the prior's agreement with a refined pose
// and the confident flag's failure score (GeometricSettings::flag_bias and the flag_w_ weights).
#pragma once

#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "i2p/engines/geometric_engine.hpp"
#include "i2p/engines/verification.hpp"
#include "scaled_icp.hpp"

namespace i2p::engines::geometric {

// Structure points tested by the agreement of the final pose and of its slides and turns (the flag, the axis
// climb).
inline constexpr int kFinalAgreementPoints = 4000;

// The prior's agreement with a refined pose (verification.hpp), its depths corrected by the estimated global
// scale and, with agreement_uses_field, by the smooth scale field too; at most max_points points tested.
// cloud_ground_y: ground_height_y of the input's cloud.
PriorAgreement fit_agreement(const data::RegistrationInput& in, double cloud_ground_y, const IcpResult& fit,
                             int max_points, const GeometricSettings& s);
// The same for the fit's pose slid along the camera's optical axis by each of slides_m (m, + = forward).
std::vector<PriorAgreement> fit_agreement_slid(const data::RegistrationInput& in, double cloud_ground_y,
                                               const IcpResult& fit, const std::vector<double>& slides_m,
                                               int max_points, const GeometricSettings& s,
                                               int max_projected = 0);
// The prior's scale k(col, row) that fit_agreement corrects the cloud's depths by (prior depth = k x true
// depth): the fit's global scale and, with agreement_uses_field, its scale field; 1 without a scale.
std::function<double(int, int)> fit_scale_at(const data::RegistrationInput& in, const IcpResult& fit,
                                             const GeometricSettings& s);

// With record_flag_features, where the axis climb moved the pose and the final pose passed the flag: whether
// the pose the climb left passed it too (1 or 0; the result is confident only if it did).
inline constexpr const char* kDiagnosticFlagLeftConfident = "flag_left_confident";

// Whether the flag's failure score is below -margin (0 for the search's poses; flag_rescued_margin, clamped
// at 0, for a pose the scaled rescue found) and `share` at least flag_min_agreement, i.e. the pose is to be
// called confident. `share`: the final pose's agreement (> 0); `screened`: every screened start's pose and
// agreement (the nearest rival). With `features`, every term is computed and appended to it
// (GeometricSettings::record_flag_features); without, a term that cannot move the score across 0 is skipped
// (the flag is the same).
bool flag_says_confident(const data::RegistrationInput& in, double cloud_ground_y, const IcpResult& fit,
                         double share, const std::vector<std::pair<geometry::Pose, double>>& screened,
                         const GeometricSettings& s, double margin = 0,
                         std::vector<std::pair<std::string, double>>* features = nullptr);

// The slides +d, -d for d = min_m, min_m + step_m, .. <= range_m (m, + = forward); none when step_m or
// range_m <= 0.
std::vector<double> axis_slides_m(double min_m, double step_m, double range_m);

// The agreement profile along the camera's optical axis: the fit's pose slid by 0 (first), then +d, -d for
// d = min_m, min_m + step_m, .. <= range_m (m, + = forward), same scale field, no refinement, each on at most
// max_points tested and max_projected projected points (fit_agreement_slid). Empty when step_m or range_m
// <= 0.
struct AxisProfile {
  std::vector<double> slides_m;
  std::vector<double> shares;
};
AxisProfile axis_profile(const data::RegistrationInput& in, double cloud_ground_y, const IcpResult& fit,
                         double min_m, double step_m, double range_m, int max_points, int max_projected,
                         const GeometricSettings& s);
// The slides (m) of the profile's local maxima along the axis that agree by at least `gain` more than the
// pose itself, highest first, at most `count`.
std::vector<double> profile_maxima_above(const AxisProfile& p, double gain, int count);

// The axis check (GeometricSettings::axis_check_*): whether the pose slid along the camera's optical axis by
// one of the checked slides agrees with the prior within axis_check_margin of the pose's own agreement,
// both measured alike (on axis_check_projected of the cloud's structure points).
bool ambiguous_along_axis(const data::RegistrationInput& in, double cloud_ground_y, const IcpResult& fit,
                          const GeometricSettings& s);

}  // namespace i2p::engines::geometric
