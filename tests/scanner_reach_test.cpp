// The image's surface above the scanner's highest beam (GeometricSettings::scanner_top_margin_deg, off by
// default, set to 0.5 degrees here): a LiDAR with a top beam of +2 degrees sees only the lower part of a
// tree's crown or a lamp's head near the road, while the camera sees all of it. Lifted, that upper surface
// has nothing of its own to match; the refinement paired it with the lower part and moved the camera forward,
// out of the truth. With the input's scanner origin and top elevation, the engine lifts only what the scanner
// could have seen.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "geometric/surface.hpp"  // the engine's private unit (core/engines/src)
#include "geometric_test_settings.hpp"
#include "i2p/data/random.hpp"
#include "i2p/engines/geometric_engine.hpp"
#include "i2p/geometry/metrics.hpp"
#include "i2p/synth/generator.hpp"

using namespace i2p;

namespace {

constexpr int kScenes = 12;

// The refinement from the initial guess alone (geometric_test_settings.hpp) with the reach on.
engines::GeometricSettings reach_on() {
  engines::GeometricSettings s = test::refinement_only();
  s.scanner_top_margin_deg = 0.5;
  return s;
}

// The scene's exact depth as the prior (confidence 1; sky: no depth): whatever the refinement does to the
// truth is then its own doing, not the prior's.
data::DepthPrior exact_prior(const synth::SyntheticFrame& f) {
  data::DepthPrior p;
  p.depth_m = f.depth_gt_m;
  p.confidence = f.depth_gt_m;
  for (float& c : p.confidence.values) c = c > 0 ? 1.0f : 0.0f;
  return p;
}

// Protocol sample k of rural road k with the exact prior, its rig's scanner origin (and with scanner_top the
// scanner's top elevation) set, the truth as the initial guess.
data::Sample rural_sample(std::uint64_t k, bool scanner_top) {
  synth::SynthSettings settings;
  settings.scene_family = synth::SceneFamily::kRural;
  const auto f = synth::make_synthetic_frame(data::derive_seed(47, {k}), settings);
  const data::PointCloud cam{f.T_cam_velo.apply(f.cloud_velo.xyz_m), f.cloud_velo.intensity};
  auto frame =
      data::make_protocol_frame("r", f.image, f.camera, exact_prior(f), cam, data::ProtocolSettings::kitti());
  frame.scanner_origin_cam_m = f.T_cam_velo.translation_m();
  if (scanner_top) frame.scanner_top_elevation_deg = settings.lidar.upper_top_deg;
  auto s = data::make_sample(frame, data::ProtocolSettings::kitti(), data::CropMode::kCentre, k);
  EXPECT_TRUE(s.ok());
  s->input.T_cam_cloud_init = s->T_cam_cloud_gt;
  return std::move(*s);
}

engines::RegistrationResult run(const engines::GeometricSettings& s, const data::Sample& smp) {
  auto engine = engines::make_geometric_engine(s);
  const data::RegistrationInput* in = &smp.input;
  return engine->register_batch({&in, 1}).front();
}

double median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

}  // namespace

// The point-to-plane refinement alone (no edge term), as the candidates' quick refinements run it, from the
// truth with an exact prior: without the reach it moves the camera off the truth, with it it stays.
TEST(ScannerReach, SurfaceTheScannerCouldNotSeeDoesNotPullTheRefinementOffTheTruth) {
  engines::GeometricSettings with = reach_on();
  with.edge_iterations = 0;
  engines::GeometricSettings without = with;
  without.scanner_top_margin_deg = -1;
  std::vector<double> rte_with, rte_without;
  for (std::uint64_t k = 0; k < kScenes; ++k) {
    const auto smp = rural_sample(k, true);
    const auto a = run(with, smp), b = run(without, smp);
    ASSERT_TRUE(a.status.ok() && b.status.ok());
    rte_with.push_back(geometry::pose_error(a.T_cam_cloud, smp.T_cam_cloud_gt).rte_m);
    rte_without.push_back(geometry::pose_error(b.T_cam_cloud, smp.T_cam_cloud_gt).rte_m);
  }
  const double m_with = median(rte_with), m_without = median(rte_without);
  RecordProperty("median_rte_with_m", std::to_string(m_with));
  RecordProperty("median_rte_without_m", std::to_string(m_without));
  EXPECT_LT(m_with, 0.7 * m_without) << "from the truth, the refinement of " << kScenes
                                     << " rural roads drifts as far with the reach as without it";
}

TEST(ScannerReach, WithoutTheTopElevationEveryPointIsLifted) {
  // The input that does not say how high its scanner reached is registered as with the setting off.
  engines::GeometricSettings off = reach_on();
  off.scanner_top_margin_deg = -1;
  for (std::uint64_t k = 0; k < 3; ++k) {
    const auto smp = rural_sample(k, false);
    const auto a = run(reach_on(), smp), b = run(off, smp);
    EXPECT_TRUE(a.T_cam_cloud.matrix().isApprox(b.T_cam_cloud.matrix(), 1e-12)) << "road " << k;
    EXPECT_EQ(a.agreement, b.agreement);
  }
}

// The mask alone, on random points seen from random scanner origins: it keeps exactly the points at or below
// the elevation, in their order, each with its own weight.
TEST(ScannerReach, KeepsExactlyThePointsAtOrBelowTheElevationInOrder) {
  data::Rng rng(2032);
  for (int trial = 0; trial < 40; ++trial) {
    const int n = 500;
    Eigen::Matrix3Xf points(3, n);
    Eigen::VectorXf weights(n);
    for (int i = 0; i < n; ++i) {
      points.col(i) << static_cast<float>(rng.uniform(-20, 20)), static_cast<float>(rng.uniform(-8, 3)),
          static_cast<float>(rng.uniform(0.5, 60));
      weights[i] = static_cast<float>(i);  // the weight names the point
    }
    const Eigen::Vector3d origin(rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5));
    const double max_deg = rng.uniform(-10, 30);
    std::vector<int> expected;
    int on_boundary = 0;
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d v = points.col(i).cast<double>() - origin;
      const double elevation_deg = std::atan2(-v.y(), std::hypot(v.x(), v.z())) * 180.0 / M_PI;
      if (std::abs(elevation_deg - max_deg) < 1e-6) ++on_boundary;  // either answer is right there
      if (elevation_deg <= max_deg) expected.push_back(i);
    }
    ASSERT_EQ(on_boundary, 0) << "trial " << trial << ": draw again";
    Eigen::Matrix3Xf kept = points;
    Eigen::VectorXf kept_w = weights;
    engines::geometric::keep_seen_by_scanner(kept, kept_w, origin, max_deg);
    ASSERT_EQ(kept.cols(), kept_w.size());
    ASSERT_EQ(static_cast<size_t>(kept.cols()), expected.size()) << "trial " << trial;
    ASSERT_GT(expected.size(), 0u);
    ASSERT_LT(expected.size(), static_cast<size_t>(n));
    for (Eigen::Index k = 0; k < kept.cols(); ++k) {
      const int i = static_cast<int>(kept_w[k]);
      ASSERT_EQ(i, expected[static_cast<size_t>(k)]) << "trial " << trial;
      EXPECT_EQ(kept.col(k), points.col(i));
    }
  }
}
