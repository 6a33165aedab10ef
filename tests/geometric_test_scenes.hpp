// Scenes and helpers shared by the geometric engine's tests (geometric_engine_test.cpp,
// stage_rescue_test.cpp, the checks' tests).
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <map>
#include <string>

#include "i2p/data/protocol.hpp"
#include "i2p/data/random.hpp"
#include "i2p/engines/engine.hpp"
#include "i2p/engines/geometric_engine.hpp"
#include "i2p/geometry/metrics.hpp"
#include "i2p/geometry/pose.hpp"
#include "i2p/synth/generator.hpp"

namespace i2p::test {

struct Fixture {
  data::ProtocolFrame frame;
  data::Sample base;  // one protocol sample of the frame; its cloud is re-perturbed below
};

inline const Fixture& scene(std::uint64_t index) {
  static std::map<std::uint64_t, Fixture> cache;
  auto it = cache.find(index);
  if (it != cache.end()) return it->second;
  auto f = synth::make_synthetic_frame(data::derive_seed(3, {index}));
  const data::PointCloud cam{f.T_cam_velo.apply(f.cloud_velo.xyz_m), f.cloud_velo.intensity};
  Fixture fx;
  fx.frame =
      data::make_protocol_frame("s", f.image, f.camera, f.prior.prior, cam, data::ProtocolSettings::kitti());
  fx.frame.scanner_origin_cam_m = f.T_cam_velo.translation_m();
  auto s = data::make_sample(fx.frame, data::ProtocolSettings::kitti(), data::CropMode::kCentre, index);
  EXPECT_TRUE(s.ok());
  fx.base = std::move(*s);
  return cache.emplace(index, std::move(fx)).first->second;
}

// The sample's input with its cloud perturbed by P (yaw about y, then a ground-plane translation).
inline data::Sample perturbed(const Fixture& fx, double yaw_deg, double tx, double tz) {
  data::Sample s = fx.base;
  const geometry::Pose P = geometry::Pose::from_yaw_y(yaw_deg * M_PI / 180.0, {tx, 0, tz});
  const Eigen::Matrix3Xf cloud_cam = fx.base.T_cam_cloud_gt.apply(fx.base.input.cloud.xyz_m);
  s.input.cloud.xyz_m = P.apply(cloud_cam);
  s.T_cam_cloud_gt = P.inverse();
  return s;
}

// The rendered depth as the prior, fully confident where there is a surface (no prior error at all).
inline data::DepthPrior exact_prior(const synth::SyntheticFrame& f) {
  data::DepthPrior exact;
  exact.depth_m = f.depth_gt_m;
  exact.confidence = data::GridF(f.depth_gt_m.width, f.depth_gt_m.height, 1.0f);
  for (size_t k = 0; k < exact.depth_m.size(); ++k)
    if (exact.depth_m.values[k] <= 0) exact.confidence.values[k] = 0;
  return exact;
}

// A frame of the family drawn from derive_seed(seed_basis, {seed}) with its rendered depth as the prior, the
// cloud in the camera frame (the true pose is the identity), and the scanner's origin and top beam as the
// evaluation's frames carry them.
inline data::RegistrationInput exact_input(synth::SceneFamily family, std::uint64_t seed_basis,
                                           std::uint64_t seed) {
  synth::SynthSettings settings;
  settings.scene_family = family;
  const synth::SyntheticFrame f =
      synth::make_synthetic_frame(data::derive_seed(seed_basis, {seed}), settings);
  data::RegistrationInput in;
  in.image = f.image;
  in.camera = f.camera;
  in.prior = exact_prior(f);
  in.cloud = data::PointCloud{f.T_cam_velo.apply(f.cloud_velo.xyz_m), f.cloud_velo.intensity};
  in.scanner_origin_cam_m = f.T_cam_velo.translation_m();
  in.scanner_top_elevation_deg = settings.lidar.upper_top_deg;
  return in;
}

// A named figure of the result's diagnostics, or NaN when it is missing.
inline double diagnostic(const engines::RegistrationResult& r, const std::string& name) {
  for (const auto& [n, v] : r.diagnostics)
    if (n == name) return v;
  return std::numeric_limits<double>::quiet_NaN();
}

inline engines::RegistrationResult run(const engines::Engine& e, const data::RegistrationInput& in) {
  const data::RegistrationInput* p = &in;
  auto r = e.register_batch({&p, 1});
  EXPECT_EQ(r.size(), 1u);
  return r[0];
}

// A check that runs after the flag, in the engine, on the first four urban scenes (given the scanner's top
// beam): with `measured` the right and confident poses carry no diagnostic `vetoed`; with `strict` each of
// them comes back not confident, prior_disagrees, with `vetoed` 1. At least 3 of the 4 must be right and
// confident.
inline void expect_check_vetoes(const engines::GeometricSettings& measured,
                                const engines::GeometricSettings& strict, const char* vetoed) {
  const auto by_measured = engines::make_geometric_engine(measured);
  const auto vetoing = engines::make_geometric_engine(strict);
  int confident = 0;
  for (std::uint64_t k = 0; k < 4; ++k) {
    const Fixture& fx = scene(k);
    data::RegistrationInput in = fx.base.input;
    in.scanner_top_elevation_deg = synth::LidarSettings{}.upper_top_deg;
    const auto r = run(*by_measured, in);
    const auto error = geometry::pose_error(r.T_cam_cloud, fx.base.T_cam_cloud_gt);
    if (!r.confident || error.rte_m > 2.0) continue;
    ++confident;
    EXPECT_TRUE(std::isnan(diagnostic(r, vetoed))) << "scene " << k;
    const auto v = run(*vetoing, in);
    EXPECT_FALSE(v.confident) << "scene " << k;
    EXPECT_EQ(engines::uncertain_reason(v), engines::UncertainReason::kPriorDisagrees) << "scene " << k;
    EXPECT_EQ(diagnostic(v, vetoed), 1.0) << "scene " << k;
  }
  EXPECT_GE(confident, 3) << "urban scenes with the default prior come back right and confident";
}

}  // namespace i2p::test
