// The geometric engine's coverage check (core/engines/src/geometric/prior_coverage.hpp): the agreement read
// from the prior's side. At the true pose the cloud holds the prior's near structure; a pose turned away from
// the road does not, whatever share of the little cloud it sees agrees.
#include "geometric/prior_coverage.hpp"  // the engine's private unit (core/engines/src)

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "geometric/pose_moves.hpp"
#include "geometric_test_scenes.hpp"
#include "i2p/engines/surface_lifting.hpp"
#include "i2p/engines/verification.hpp"

using namespace i2p;
using engines::geometric::PriorCoverage;

namespace {

data::RegistrationInput exact_input(synth::SceneFamily family, std::uint64_t seed) {
  return test::exact_input(family, 61, seed);
}

PriorCoverage coverage_at(const data::RegistrationInput& in, const geometry::Pose& T) {
  const engines::GeometricSettings s;
  return engines::geometric::prior_coverage(in, engines::ground_height_y(in.cloud.xyz_m),
                                            engines::geometric::IcpResult{T, Eigen::VectorXd()}, s);
}

}  // namespace

TEST(PriorCoverage, TheTruePoseCoversThePriorsNearStructureAndATurnedPoseDoesNot) {
  constexpr int kScenes = 4;
  int turned_poses = 0;
  double drop = 0;
  for (synth::SceneFamily family : {synth::SceneFamily::kRural, synth::SceneFamily::kUrban})
    for (std::uint64_t k = 0; k < kScenes; ++k) {
      const data::RegistrationInput in = exact_input(family, k);
      const std::string name = synth::scene_family_name(family) + " " + std::to_string(k);
      const PriorCoverage truth = coverage_at(in, geometry::Pose{});
      ASSERT_GE(truth.tested, 100) << name << ": a street has near structure";
      EXPECT_GE(truth.share, 0.8) << name << ": the cloud holds the exact prior's structure";
      for (double yaw_deg : {-120.0, -60.0, 60.0, 120.0}) {
        const PriorCoverage turned =
            coverage_at(in, engines::geometric::turned_about_camera(geometry::Pose{}, yaw_deg));
        EXPECT_LT(turned.share, truth.share - 0.2) << name << ", turned " << yaw_deg << " deg";
        drop += truth.share - turned.share;
        ++turned_poses;
      }
    }
  std::printf("mean coverage drop of a pose turned 60-120 deg: %.3f\n", drop / turned_poses);
}

TEST(PriorCoverage, OnlyWhatTheScannerCouldSeeIsTested) {
  data::RegistrationInput in = exact_input(synth::SceneFamily::kRural, 0);
  in.scanner_top_elevation_deg.reset();
  const PriorCoverage unknown = coverage_at(in, geometry::Pose{});
  EXPECT_FALSE(unknown.beam_known);
  EXPECT_FALSE(engines::geometric::coverage_vetoes(PriorCoverage{0.0, 1000, false}, 0.5))
      << "without the beam the check does not decide";
  EXPECT_TRUE(engines::geometric::coverage_vetoes(PriorCoverage{0.0, 1000, true}, 0.5));
  EXPECT_FALSE(engines::geometric::coverage_vetoes(PriorCoverage{0.0, 10, true}, 0.5)) << "too few cells";
  const int all = unknown.tested;
  int last = all;
  for (double top_deg : {30.0, 2.0, -2.0, -10.0, -89.0}) {
    in.scanner_top_elevation_deg = top_deg;
    const int tested = coverage_at(in, geometry::Pose{}).tested;
    EXPECT_LE(tested, last) << "a lower top beam tests no more cells (" << top_deg << " deg)";
    last = tested;
  }
  EXPECT_LT(last, all / 10) << "little of the structure lies below a beam pointing down at -89 deg";
}

TEST(PriorCoverage, EmptyOrMismatchedPriorMeasuresNothing) {
  data::RegistrationInput in = exact_input(synth::SceneFamily::kUrban, 0);
  data::DepthPrior small;  // a prior of another size than the image
  small.depth_m = data::GridF(in.camera.width / 2, in.camera.height / 2, 10.0f);
  small.confidence = data::GridF(in.camera.width / 2, in.camera.height / 2, 1.0f);
  for (const data::DepthPrior& prior : {data::DepthPrior{}, small}) {
    in.prior = prior;
    const PriorCoverage c = coverage_at(in, geometry::Pose{});
    EXPECT_EQ(c.tested, 0);
    EXPECT_EQ(c.share, 0.0);
  }
}

// The check in the engine: above 1 every pose that reaches it is vetoed, with its reason and diagnostic; at
// the value it was measured at (0.55) the right poses of ordinary streets pass it.
TEST(CoverageCheck, VetoesBelowItsThresholdWithTheReasonAndLetsRightStreetPosesThrough) {
  engines::GeometricSettings measured, strict;
  measured.coverage_check_min = 0.55;
  strict.coverage_check_min = 1.01;
  test::expect_check_vetoes(measured, strict, engines::geometric::kDiagnosticCoverageVetoed);
}
