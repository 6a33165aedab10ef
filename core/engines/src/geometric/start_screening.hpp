// The screening of starts (private to the geometric engine): each start gets screen_iterations ICP steps on
// the screening subset, then the prior's agreement with it (at 2000 points); the object owns the winner (the
// refinement the prior agrees with most, by the margins the callers give) and every screened start's pose and
// agreement (the confident flag's rivals).
#pragma once

#include <utility>
#include <vector>

#include "confidence.hpp"
#include "scaled_icp.hpp"

namespace i2p::engines::geometric {

// What every screening of one registration shares. References must outlive the StartScreening.
struct ScreeningContext {
  const data::RegistrationInput& in;
  double cloud_ground_y = 0;  // ground_height_y of the input's cloud
  const Surface& surf;
  const solvers::PointIndex& index;
  NormalCache& normals;
  const std::vector<Eigen::Index>& screen;  // surface points of a screening
  const std::vector<Eigen::Index>& coarse;  // surface points of a quick (candidate's) refinement
  Eigen::VectorXd start_log_scale;          // every screening's starting scale (the chosen candidate's)
  const GeometricSettings& s;
};

class StartScreening {
 public:
  explicit StartScreening(ScreeningContext c) : c_(std::move(c)) {}

  // Screens start T; it replaces the winner when it is the first or the prior agrees with it by more than
  // `margin` over the winner. Returns whether it did.
  bool screen(const geometry::Pose& T, bool first, double margin);
  // A candidate's quick refinement from T (from the winner's scale); the result is screened (replacing the
  // winner by `margin`: rescue_margin when not given) when the prior then agrees with it by more than
  // `threshold`. Returns whether it replaced the winner.
  bool quick_then_screen(const geometry::Pose& T, double threshold);
  bool quick_then_screen(const geometry::Pose& T, double threshold, double margin);

  const IcpResult& winner() const { return winner_; }
  const PriorAgreement& winner_agreement() const { return agreement_; }
  // Every screened start's refined pose and agreement, in screening order.
  const std::vector<std::pair<geometry::Pose, double>>& screened() const { return screened_; }

 private:
  ScreeningContext c_;
  IcpResult winner_;
  PriorAgreement agreement_;
  std::vector<std::pair<geometry::Pose, double>> screened_;
};

}  // namespace i2p::engines::geometric
