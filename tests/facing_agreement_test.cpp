// The geometric engine's facing check (core/engines/src/geometric/facing_agreement.hpp): on a highway seen
// with an exact prior, the surfaces that face the camera agree at the true pose and stop agreeing when the
// camera slides along the road, by far more than the plain agreement does (the hedges and rails along the
// road keep agreeing); with the check on, the engine calls a pose below facing_check_min not confident.
#include "geometric/facing_agreement.hpp"  // the engine's private unit (core/engines/src)

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "geometric/pose_moves.hpp"
#include "geometric_test_scenes.hpp"
#include "i2p/engines/surface_lifting.hpp"
#include "i2p/engines/verification.hpp"
#include "i2p/solvers/point_index.hpp"

using namespace i2p;
using engines::geometric::FacingAgreement;

namespace {

// A highway frame with its exact depth as the prior, the cloud in the camera frame (the true pose is the
// identity).
data::RegistrationInput highway_input(std::uint64_t seed) {
  return test::exact_input(synth::SceneFamily::kHighway, 57, seed);
}

struct Measured {
  FacingAgreement facing;
  double plain = 0;  // the plain agreement (verification.hpp)
};

Measured measure(const data::RegistrationInput& in, const geometry::Pose& T) {
  const engines::GeometricSettings s;
  solvers::PointIndex index(in.cloud.xyz_m);
  engines::geometric::NormalCache normals(index, s.normal_neighbours, s.normal_min_ratio);
  const double ground_y = engines::ground_height_y(in.cloud.xyz_m);
  const engines::geometric::IcpResult fit{T, Eigen::VectorXd()};
  return {engines::geometric::facing_agreement(in, ground_y, fit, normals, 4000, s),
          engines::prior_agreement(in, T, 4000, 1.0, ground_y).share};
}

}  // namespace

TEST(FacingAgreement, FacingSurfacesTellASlideAlongTheRoadThatThePlainAgreementBarelySees) {
  constexpr int kScenes = 6;
  double facing_drop = 0, plain_drop = 0;
  for (std::uint64_t k = 0; k < kScenes; ++k) {
    const data::RegistrationInput in = highway_input(k);
    const Measured truth = measure(in, geometry::Pose{});
    ASSERT_GE(truth.facing.tested, 20) << "scene " << k << ": a highway has posts, signs and vehicles";
    EXPECT_GE(truth.facing.share, 0.8) << "scene " << k << ": the exact prior agrees at the true pose";
    for (double d_m : {-3.0, 3.0}) {
      const Measured slid = measure(in, engines::geometric::slid_along_axis(geometry::Pose{}, d_m));
      EXPECT_LT(slid.facing.share, truth.facing.share) << "scene " << k << ", slide " << d_m << " m";
      facing_drop += truth.facing.share - slid.facing.share;
      plain_drop += truth.plain - slid.plain;
    }
  }
  facing_drop /= 2 * kScenes;
  plain_drop /= 2 * kScenes;
  std::printf("mean drop under a 3 m slide: facing share %.3f, plain agreement %.3f\n", facing_drop,
              plain_drop);
  EXPECT_GE(facing_drop, 0.2) << "mean drop of the facing share under a 3 m slide";
  EXPECT_GE(facing_drop, 2 * plain_drop) << "the plain agreement's mean drop: " << plain_drop;
}

TEST(FacingAgreement, TheTermLeansOnThePriorShareWhenFewPointsFaceTheCamera) {
  using engines::geometric::facing_term;
  EXPECT_DOUBLE_EQ(facing_term(FacingAgreement{1.0, 0}), engines::geometric::kFacingPriorShare);
  EXPECT_NEAR(facing_term(FacingAgreement{0.9, 100000}), 0.9, 1e-3);
  // Monotone in the evidence: more facing points that agree raise the term, more that disagree lower it.
  for (int n : {1, 10, 100})
    EXPECT_LT(facing_term(FacingAgreement{0.0, n}), facing_term(FacingAgreement{1.0, n}));
  EXPECT_LT(facing_term(FacingAgreement{0.0, 100}), facing_term(FacingAgreement{0.0, 10}));
  EXPECT_GT(facing_term(FacingAgreement{1.0, 100}), facing_term(FacingAgreement{1.0, 10}));
}

// The check in the engine: at facing_check_min 1 every pose that reaches it is vetoed (the term stays below
// 1), with its reason and diagnostic; at the value it was measured at (0.3) the right poses of ordinary
// streets pass it.
TEST(FacingCheck, VetoesBelowItsThresholdWithTheReasonAndLetsRightStreetPosesThrough) {
  engines::GeometricSettings measured, strict;
  measured.facing_check_min = 0.3;
  strict.facing_check_min = 1.0;
  test::expect_check_vetoes(measured, strict, engines::geometric::kDiagnosticFacingVetoed);
}

TEST(FacingAgreement, EmptyOrMismatchedPriorMeasuresNothing) {
  data::RegistrationInput in = highway_input(0);
  data::DepthPrior small;  // a prior of another size than the image
  small.depth_m = data::GridF(in.camera.width / 2, in.camera.height / 2, 10.0f);
  small.confidence = data::GridF(in.camera.width / 2, in.camera.height / 2, 1.0f);
  for (const data::DepthPrior& prior : {data::DepthPrior{}, small}) {
    in.prior = prior;
    const Measured m = measure(in, geometry::Pose{});
    EXPECT_EQ(m.facing.tested, 0);
    EXPECT_EQ(m.facing.share, 0.0);
    EXPECT_DOUBLE_EQ(engines::geometric::facing_term(m.facing), engines::geometric::kFacingPriorShare);
  }
}
