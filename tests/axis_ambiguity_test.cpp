// The geometric engine where the scene cannot tell it where along the road the camera is: the corridor family
// (i2p-synth --scene corridor: every cross-section alike) must come back not confident with the reason
// ambiguous_along_axis; the check must not take confidence from poses that are right on ordinary streets.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "geometric_test_settings.hpp"
#include "i2p/data/random.hpp"
#include "i2p/engines/geometric_engine.hpp"
#include "i2p/geometry/metrics.hpp"
#include "i2p/synth/generator.hpp"

using namespace i2p;

namespace {

// One protocol sample (KITTI's crop and perturbation) of a frame.
data::Sample sample_of(const synth::SyntheticFrame& f, std::uint64_t index) {
  const data::PointCloud cam{f.T_cam_velo.apply(f.cloud_velo.xyz_m), f.cloud_velo.intensity};
  auto frame =
      data::make_protocol_frame("s", f.image, f.camera, f.prior.prior, cam, data::ProtocolSettings::kitti());
  frame.scanner_origin_cam_m = f.T_cam_velo.translation_m();
  auto s = data::make_sample(frame, data::ProtocolSettings::kitti(), data::CropMode::kCentre, index);
  EXPECT_TRUE(s.ok());
  return std::move(*s);
}

data::Sample family_sample(synth::SceneFamily family, std::uint64_t k) {
  synth::SynthSettings settings;
  settings.scene_family = family;
  return sample_of(synth::make_synthetic_frame(data::derive_seed(31, {k}), settings), k);
}

engines::RegistrationResult run(const engines::GeometricSettings& s, const data::Sample& smp) {
  auto engine = engines::make_geometric_engine(s);
  const data::RegistrationInput* in = &smp.input;
  return engine->register_batch({&in, 1}).front();
}

constexpr int kScenes = 8;

}  // namespace

TEST(AxisCheck, ACorridorComesBackNotConfidentAndSaysWhy) {
  engines::GeometricSettings off;
  off.axis_check_range_m = 0;
  int ambiguous = 0, confident_without_check = 0;
  for (std::uint64_t k = 0; k < kScenes; ++k) {
    const auto smp = family_sample(synth::SceneFamily::kCorridor, k);
    const auto r = run({}, smp);
    EXPECT_FALSE(r.confident) << "corridor " << k << ": a corridor cannot be located along its axis";
    EXPECT_NE(engines::uncertain_reason(r), engines::UncertainReason::kNone);
    ambiguous += engines::uncertain_reason(r) == engines::UncertainReason::kAmbiguousAlongAxis;
    // Without the check the prior agrees so well everywhere along the corridor that the score is confident:
    // the check is what says no (and this test fails without it).
    confident_without_check += run(off, smp).confident;
  }
  EXPECT_GE(ambiguous, kScenes - 1) << "the reason is the axis, not the prior";
  EXPECT_GE(confident_without_check, kScenes / 2);
}

// The self-similarity check alone (the agreement's axis check and the corridor search off): the scan of a
// corridor lies on itself however far it is moved along the camera's axis, so the check says
// ambiguous_along_axis whatever the prior; on streets with anything along them it measures far less. The
// measure is recorded with record_flag_features, and the test fails when the check is off (then the score
// calls corridors confident).
double self_similarity_of(const engines::RegistrationResult& r) {
  for (const auto& [name, value] : r.diagnostics)
    if (name == "axis_self_similarity") return value;
  ADD_FAILURE() << "no axis_self_similarity diagnostic";
  return -1;
}

TEST(SelfSimilarityCheck, ACorridorsScanIsTheSameAlongItsAxisAndAStreetsIsNot) {
  // The defaults with the agreement's axis check and the corridor search off.
  engines::GeometricSettings only;
  only.axis_check_margin = -1;  // no slide agrees within a negative margin
  only.corridor_starts = 0;
  only.record_flag_features = true;
  engines::GeometricSettings none = only;
  none.self_similar_share = 0;
  int confident_without = 0;
  for (std::uint64_t k = 0; k < kScenes; ++k) {
    const auto smp = family_sample(synth::SceneFamily::kCorridor, k);
    const auto r = run(only, smp);
    EXPECT_GE(self_similarity_of(r), only.self_similar_share) << "corridor " << k;
    EXPECT_FALSE(r.confident) << "corridor " << k;
    confident_without += run(none, smp).confident;
  }
  EXPECT_GE(confident_without, kScenes / 2) << "the check is what says no";
  for (auto family : {synth::SceneFamily::kUrban, synth::SceneFamily::kSuburban})
    for (std::uint64_t k = 0; k < kScenes; ++k) {
      const auto smp = family_sample(family, k);
      const auto r = run(only, smp);
      EXPECT_LT(self_similarity_of(r), 0.95) << synth::scene_family_name(family) << " " << k;
    }
}

TEST(AxisCheck, RightPosesOnOrdinaryStreetsKeepTheirConfidence) {
  int right = 0, right_and_confident = 0;
  for (std::uint64_t k = 0; k < kScenes; ++k) {
    const auto smp = family_sample(synth::SceneFamily::kSuburban, k);
    const auto r = run({}, smp);
    if (!geometry::pose_error(r.T_cam_cloud, smp.T_cam_cloud_gt).success) continue;
    ++right;
    right_and_confident += r.confident;
    EXPECT_FALSE(engines::uncertain_reason(r) == engines::UncertainReason::kAmbiguousAlongAxis)
        << "suburban " << k;
  }
  EXPECT_GE(right, kScenes - 1);
  EXPECT_GE(right_and_confident, right - 1);
}

// A corridor with one distinct object beside it (a kiosk on the sidewalk, 12 + 2k m ahead): where along it
// the camera is, is fixed by the kiosk alone.
data::Sample kiosk_corridor_sample(std::uint64_t k) {
  synth::SceneInfo info;
  const std::uint64_t seed = data::derive_seed(32, {k});
  synth::Scene scene = synth::generate_scene(seed, &info, synth::SceneFamily::kCorridor);
  const float side = k % 2 ? 1.0f : -1.0f;
  const float y = scene.ground.road_centre_y_m + side * (scene.ground.road_half_width_m + 1.0f);
  synth::Primitive kiosk;
  kiosk.center = {12.0f + 2.0f * static_cast<float>(k), y, 1.3f};
  kiosk.half = {1.2f, 0.7f, 1.3f};
  kiosk.material = scene.primitives.front().material;
  scene.primitives.push_back(kiosk);
  scene.build();
  return sample_of(synth::render_synthetic_frame(scene, info, seed), k);
}

// The engine finds the pose and the check does not call it ambiguous.
TEST(AxisCheck, ACorridorWithOneKioskIsLocated) {
  int right_and_confident = 0;
  for (std::uint64_t k = 0; k < kScenes; ++k) {
    const auto smp = kiosk_corridor_sample(k);
    const auto r = run({}, smp);
    const bool right = geometry::pose_error(r.T_cam_cloud, smp.T_cam_cloud_gt).success;
    right_and_confident += right && r.confident;
    EXPECT_FALSE(!right && r.confident) << "kiosk corridor " << k << ": confidently wrong";
  }
  EXPECT_GE(right_and_confident, kScenes - 1);
}

// The corridor search: started only from the true pose slid 6-13 m along the optical axis (no global search,
// no rescue, no slide search or check), the walls hold the ICP where it starts; the profile of the prior's
// agreement along the axis peaks at the kiosk, and the search goes there. Without it the pose stays wrong.
TEST(CorridorSearch, FindsTheKioskFromAStartSlidAlongTheAxis) {
  engines::GeometricSettings s = test::refinement_only();
  s.corridor_starts = engines::GeometricSettings{}.corridor_starts;
  const engines::GeometricSettings without = test::refinement_only();
  int right = 0, right_without = 0;
  for (std::uint64_t k = 0; k < kScenes; ++k) {
    auto smp = kiosk_corridor_sample(k);
    const double d = (k % 2 ? 1.0 : -1.0) * (6.0 + static_cast<double>(k));
    smp.input.T_cam_cloud_init =
        geometry::Pose(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, -d)) * smp.T_cam_cloud_gt;
    const auto r = run(s, smp);
    const bool ok = geometry::pose_error(r.T_cam_cloud, smp.T_cam_cloud_gt).success;
    right += ok;
    right_without += geometry::pose_error(run(without, smp).T_cam_cloud, smp.T_cam_cloud_gt).success;
    EXPECT_FALSE(!ok && r.confident) << "kiosk corridor " << k << " slid " << d << " m: confidently wrong";
  }
  EXPECT_GE(right, kScenes - 1);
  EXPECT_LE(right_without, kScenes / 4);
}

// The image check. The frame's image rendered again from the camera slid d_m along its optical axis, the
// cloud and the prior unchanged: the cloud and the prior still agree with the true pose, the image with a
// pose d_m ahead (where the prior points the engine somewhere the camera was not, as on a road where the
// prior agrees with a pose metres along it). The pose does not depend on the image; its confidence does.
data::Sample sample_seen_from(synth::SceneFamily family, std::uint64_t k, double d_m) {
  synth::SceneInfo info;
  const std::uint64_t seed = data::derive_seed(33, {k});
  const synth::Scene scene = synth::generate_scene(seed, &info, family);
  synth::SyntheticFrame f = synth::render_synthetic_frame(scene, info, seed);
  const geometry::Pose T_world_velo =
      geometry::Pose::from_translation({0, 0, synth::LidarSettings{}.mount_height_m});
  const geometry::Pose T_world_cam =
      T_world_velo * f.T_cam_velo.inverse() * geometry::Pose::from_translation({0, 0, d_m});
  data::GridF depth_m;
  synth::render_camera(scene, f.camera, T_world_cam, Eigen::Vector3f(0.5f, 0.3f, 0.81f).normalized(), 2.0,
                       data::derive_seed(seed, {1}), f.image, depth_m);
  return sample_of(f, k);
}

TEST(ImageCheck, AnImageSeenFromFurtherAlongTheAxisTakesConfidenceAndNotThePose) {
  engines::GeometricSettings on;
  on.image_check_gain = 0.3;  // off by default (docs/geometric-engine.md)
  engines::GeometricSettings off = on;
  off.image_check_gain = 0;
  int base = 0, kept = 0, doubted = 0;
  for (std::uint64_t k = 0; k < kScenes; ++k) {
    const auto family = k % 2 ? synth::SceneFamily::kSuburban : synth::SceneFamily::kUrban;
    const auto same = sample_seen_from(family, k, 0.0), ahead = sample_seen_from(family, k, 2.5);
    const auto r_off = run(off, same), r = run(on, same), a = run(on, ahead), a_off = run(off, ahead);
    for (const auto* x : {&r, &a, &a_off})
      EXPECT_LT(geometry::pose_error(r_off.T_cam_cloud, x->T_cam_cloud).rte_m, 1e-9)
          << "scene " << k << ": the image moved the pose";
    EXPECT_EQ(a_off.confident, r_off.confident)
        << "scene " << k << ": without the check the image has no say";
    if (!r_off.confident || !geometry::pose_error(r_off.T_cam_cloud, same.T_cam_cloud_gt).success) continue;
    ++base;
    kept += r.confident;
    doubted += !a.confident && engines::uncertain_reason(a) == engines::UncertainReason::kAmbiguousAlongAxis;
  }
  EXPECT_GE(base, kScenes - 2);
  EXPECT_GE(kept, base - 1) << "the image seen from the pose leaves right poses confident";
  // The check's threshold is set for real images' texture, well above what synthetic ones need: it catches
  // most such poses, not all.
  EXPECT_GE(doubted, base / 2) << "the image seen from 2.5 m ahead doubts them";
}

// GeometricSettings::scale_hold_vif: on rural roads the plain refinements trade the prior's global scale
// against the translation along the optical axis and carry the camera forward, even from the true pose
// (metres in a few scenes). Held where it is confounded, the scale keeps those drifts far shorter: the mean
// error along the axis from the same true poses drops well below what the free scale leaves.
TEST(ScaleHold, KeepsTheRefinementsFromDriftingAlongARuralRoad) {
  constexpr int kRural = 16;
  auto mean_drift_m = [](const engines::GeometricSettings& s) {
    double sum = 0;
    for (std::uint64_t k = 0; k < kRural; ++k) {
      auto smp = family_sample(synth::SceneFamily::kRural, 100 + k);
      smp.input.T_cam_cloud_init = smp.T_cam_cloud_gt;
      const auto r = run(s, smp);
      sum += std::abs(geometry::centre_error_cam_m(r.T_cam_cloud, smp.T_cam_cloud_gt).z());  // along the axis
    }
    return sum / kRural;
  };
  engines::GeometricSettings s = test::refinement_only();
  s.scale_hold_vif = 20;
  const double held = mean_drift_m(s);
  s.scale_hold_vif = 0;
  const double free = mean_drift_m(s);
  std::printf("from the true pose, mean |error along the axis|: held %.2f m, free %.2f m (%d rural scenes)\n",
              held, free, kRural);
  EXPECT_LT(held, 0.6 * free);
}
