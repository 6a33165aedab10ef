// The geometric engine on synthetic scenes: recovered poses from chosen perturbations (headings near +-180
// deg, translations at the protocol's limits), degenerate inputs, determinism.
#include "i2p/engines/geometric_engine.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>

#include "geometric_test_scenes.hpp"
#include "geometric_test_settings.hpp"
#include "i2p/data/prior_models.hpp"
#include "i2p/data/random.hpp"
#include "i2p/data/simulated_prior.hpp"
#include "i2p/eval/harness.hpp"
#include "i2p/geometry/metrics.hpp"
#include "i2p/synth/generator.hpp"
#include "test_support.hpp"

using namespace i2p;
using geometry::Pose;
using test::diagnostic;
using test::exact_prior;
using test::perturbed;
using test::run;
using test::scene;

// A global method cannot be trapped by the perturbation: the same scene under different perturbations (any
// heading, translations at the protocol's limits) must give the same camera pose. D = T_pred * T_gt^-1 is the
// error expressed in the camera frame, independent of the cloud's frame.
TEST(GeometricEngine, ResultDoesNotDependOnThePerturbation) {
  const auto engine = engines::make_geometric_engine();
  const double cases[][3] = {{179.5, 10, 10}, {-179.5, -10, 10}, {90, 10, -10},
                             {-45, -7, -7},   {0.5, 0, 0},       {135, 3, -9}};
  int ok = 0, n = 0, flag_right = 0, flag_right_easy = 0, far_confident = 0;
  double rte_sum = 0;
  for (std::uint64_t sc = 0; sc < 3; ++sc) {
    std::vector<Pose> errors_cam;
    std::vector<bool> succeeded;
    for (const auto& c : cases) {
      const auto s = perturbed(scene(sc), c[0], c[1], c[2]);
      const auto r = run(*engine, s.input);
      ASSERT_TRUE(r.status.ok()) << r.status.error().message;
      EXPECT_FALSE(r.stages.empty());
      EXPECT_GT(r.iterations, 0);
      ASSERT_TRUE(r.agreement.has_value());  // the figure the flag rests on
      // The default simulated prior's pixel noise (0.012-0.015 in i2p-eval's sets) is below the smoothing's
      // threshold, and the result says so.
      EXPECT_GT(diagnostic(r, "prior_pixel_noise_log"), 0.005);
      EXPECT_LT(diagnostic(r, "prior_pixel_noise_log"), engines::GeometricSettings{}.lift_smooth_above_noise);
      EXPECT_EQ(diagnostic(r, "prior_smoothed"), 0.0);
      const auto e = geometry::pose_error(r.T_cam_cloud, s.T_cam_cloud_gt);
      errors_cam.push_back(r.T_cam_cloud * s.T_cam_cloud_gt.inverse());
      succeeded.push_back(e.success);
      flag_right += r.confident == e.success;
      if (sc > 0) flag_right_easy += r.confident == e.success;
      if (e.rte_m > 3.0 && r.confident) ++far_confident;
      std::printf("scene %d case %d: RTE %.2f m RRE %.2f deg confident %d fitness %.2f\n",
                  static_cast<int>(sc), static_cast<int>(n % 6), e.rte_m, e.rre_deg, r.confident ? 1 : 0,
                  r.fitness);
      ++n;
      if (e.success) {
        ++ok;
        rte_sum += e.rte_m;
      }
    }
    // Where it succeeds, it lands in the same place whatever the perturbation (failures may land anywhere).
    // Scene 0 is a street: before the rescue stage its results lay 1.0-1.5 m off on either side of the truth,
    // or 6.7 m off; now all six within 0.6 m of it, in two groups under 0.5 m apart.
    const auto first = std::find(succeeded.begin(), succeeded.end(), true) - succeeded.begin();
    for (size_t k = static_cast<size_t>(first) + 1; k < errors_cam.size(); ++k) {
      if (!succeeded[k]) continue;
      const auto d = geometry::pose_error(errors_cam[k], errors_cam[static_cast<size_t>(first)]);
      EXPECT_LT(d.rte_m, 0.5) << "scene " << sc << ", case " << k << " vs case " << first;
      EXPECT_LT(d.rre_geodesic_deg, 1.0) << "scene " << sc << ", case " << k << " vs case " << first;
    }
  }
  // All 18 succeed today (12 before the rescue stage: scene 0's street held the ICP 1-2.2 m off along it, or
  // 6.7 m off in two cases that the search's candidates led to); one may slip.
  EXPECT_GE(ok, 17) << ok << " of " << n;
  EXPECT_LT(rte_sum / std::max(ok, 1), 0.5);
  // The confident flag tells the two apart: 18 of 18 today, every case of scenes 1 and 2, and no result more
  // than 3 m off is ever confident.
  EXPECT_GE(flag_right, 17) << flag_right << " of " << n;
  EXPECT_EQ(flag_right_easy, 12) << "scenes 1 and 2";
  EXPECT_EQ(far_confident, 0) << "results more than 3 m off that were confident";
}

// The first `count` scenes of i2p-eval --data synthetic --seed 7 --prior-level poor (make bench's poor set).
namespace {
Result<std::unique_ptr<eval::SampleSource>> poor_prior_set(int count) {
  eval::SyntheticSourceOptions so;
  so.count = count;
  so.seed = 7;
  so.prior_level = data::PriorLevel::kPoor;
  return eval::make_synthetic_source(so);
}
}  // namespace

// The confident flag's failure score (GeometricSettings::flag_*) on a noisy prior, where the agreement alone
// cannot tell a correct pose from a wrong one (correct poses agree 0.6-0.75): the first 80 scenes of
// i2p-eval --data synthetic --seed 7 --prior-level poor (make bench's poor set). With the weights refitted on
// 2026-12-22 (every family and prior model of the fit seed) 12 of its 13 failures are flagged and 6 of 67
// successes, where the agreement alone at min_agreement flags 12 and 3: on this urban set the score costs
// successes for fewer confident failures elsewhere (BENCHMARK.md, "The flag refitted on the fit seeds"). 80
// scenes rather than 40: 40 held 7 failures, so one miss moved the rate by 14 points.
TEST(GeometricEngine, ConfidentFlagSeparatesFailuresOnAPoorPrior) {
  auto src = poor_prior_set(80);
  ASSERT_TRUE(src.ok()) << src.error().message;
  const engines::GeometricSettings settings;
  const auto engine = engines::make_geometric_engine(settings);
  int failures = 0, failures_flagged = 0, successes_flagged = 0, successes_flagged_by_agreement = 0;
  int failures_flagged_by_agreement = 0;
  for (size_t i = 0; i < (*src)->size(); ++i) {
    auto smp = (*src)->sample(i);
    ASSERT_TRUE(smp.ok()) << smp.error().message;
    const auto r = run(*engine, smp->input);
    ASSERT_TRUE(r.status.ok()) << r.status.error().message;
    ASSERT_TRUE(r.agreement.has_value());
    // The poor prior's pixel noise (0.024-0.030) is above the threshold: every result was smoothed.
    EXPECT_GT(diagnostic(r, "prior_pixel_noise_log"), settings.lift_smooth_above_noise) << "scene " << i;
    EXPECT_EQ(diagnostic(r, "prior_smoothed"), 1.0) << "scene " << i;
    const auto e = geometry::pose_error(r.T_cam_cloud, smp->T_cam_cloud_gt);
    std::printf("scene %zu: RTE %.2f m RRE %.2f deg agreement %.3f confident %d\n", i, e.rte_m, e.rre_deg,
                *r.agreement, r.confident ? 1 : 0);
    if (!e.success) {
      ++failures;
      failures_flagged += !r.confident;
      failures_flagged_by_agreement += *r.agreement < settings.min_agreement;
    } else {
      successes_flagged += !r.confident;
      successes_flagged_by_agreement += *r.agreement < settings.min_agreement;
    }
  }
  ASSERT_GE(failures, 8) << "the set no longer has failures to flag";
  std::printf("score: %d of %d failures, %d of %d successes flagged; agreement alone: %d, %d\n",
              failures_flagged, failures, successes_flagged, 80 - failures, failures_flagged_by_agreement,
              successes_flagged_by_agreement);
  EXPECT_GE(failures_flagged * 4, failures * 3)
      << failures_flagged << " of " << failures << " failures flagged";
  EXPECT_LE(successes_flagged * 100, 15 * (80 - failures))
      << successes_flagged << " of " << 80 - failures << " successes flagged (at most 15 %)";
  EXPECT_GE(failures_flagged, failures_flagged_by_agreement)
      << "the score leaves more failures confident than the agreement alone";
}

// The score's floor (GeometricSettings::flag_min_agreement): with a score that always says confident and the
// axis checks off, a result is confident exactly where the prior agrees at least at the floor, and the reason
// of the others is prior_disagrees; with the floor at 0 every one is confident. The poor prior's first 20
// scenes, whose agreements lie on both sides of 0.7.
TEST(GeometricEngine, NoPoseIsConfidentBelowTheAgreementFloor) {
  auto src = poor_prior_set(20);
  ASSERT_TRUE(src.ok()) << src.error().message;
  engines::GeometricSettings floor_only;
  floor_only.flag_bias = -1e3;  // the score alone would call every pose confident
  floor_only.axis_check_range_m = 0;
  floor_only.self_similar_share = 0;
  floor_only.corridor_starts = 0;
  floor_only.flag_min_agreement = 0.7;
  engines::GeometricSettings no_floor = floor_only;
  no_floor.flag_min_agreement = 0;
  const auto engine = engines::make_geometric_engine(floor_only);
  const auto engine_no_floor = engines::make_geometric_engine(no_floor);
  int above = 0, below = 0;
  for (size_t i = 0; i < (*src)->size(); ++i) {
    auto smp = (*src)->sample(i);
    ASSERT_TRUE(smp.ok()) << smp.error().message;
    const auto r = run(*engine, smp->input);
    ASSERT_TRUE(r.agreement.has_value());
    if (engines::uncertain_reason(r) == engines::UncertainReason::kTooFewPoints) continue;
    const bool at_floor = *r.agreement >= floor_only.flag_min_agreement;
    above += at_floor;
    below += !at_floor;
    EXPECT_EQ(r.confident, at_floor) << "scene " << i << ": agreement " << *r.agreement;
    if (!at_floor) {
      EXPECT_EQ(engines::uncertain_reason(r), engines::UncertainReason::kPriorDisagrees) << "scene " << i;
    }
    EXPECT_TRUE(run(*engine_no_floor, smp->input).confident) << "scene " << i;
  }
  EXPECT_GE(above, 1);
  EXPECT_GE(below, 1);
}

TEST(GeometricEngine, DegenerateInputIsNotConfidentAndNeverThrows) {
  const auto engine = engines::make_geometric_engine();
  const auto& fx = scene(0);
  data::RegistrationInput empty = fx.base.input;
  empty.cloud.xyz_m.resize(3, 0);
  empty.cloud.intensity.resize(0);
  data::RegistrationInput tiny = fx.base.input;
  tiny.cloud.xyz_m = fx.base.input.cloud.xyz_m.leftCols(10);
  tiny.cloud.intensity.resize(0);
  data::RegistrationInput no_valid_prior = fx.base.input;
  data::DepthPrior unconfident = *no_valid_prior.prior;
  std::fill(unconfident.confidence.values.begin(), unconfident.confidence.values.end(), 0.0f);
  no_valid_prior.prior = std::move(unconfident);
  data::RegistrationInput behind = fx.base.input;  // every point 5 m behind the camera, nothing in view
  behind.cloud.xyz_m = Eigen::Matrix3Xf::Random(3, 5000);
  behind.cloud.xyz_m.row(2).array() = behind.cloud.xyz_m.row(2).array() * 0.5f - 5.0f;
  behind.cloud.intensity.resize(0);
  data::RegistrationInput no_prior = fx.base.input;
  no_prior.prior = {};
  for (const auto* in : {&empty, &tiny, &no_valid_prior, &behind, &no_prior}) {
    engines::RegistrationResult r;
    EXPECT_NO_THROW(r = run(*engine, *in));
    EXPECT_FALSE(r.confident);
    EXPECT_TRUE(r.T_cam_cloud.matrix().allFinite());
  }
  EXPECT_FALSE(run(*engine, no_prior).status.ok());  // the engine needs a prior: said, not guessed
}

TEST(GeometricEngine, DeterministicAndBatchOrderIndependent) {
  const auto engine = engines::make_geometric_engine();
  const auto a = perturbed(scene(1), 60, 4, -3), b = perturbed(scene(2), -120, -6, 2);
  const auto ra = run(*engine, a.input), ra2 = run(*engine, a.input);
  EXPECT_TRUE(ra.T_cam_cloud.is_approx(ra2.T_cam_cloud, 0.0));
  const data::RegistrationInput* batch[] = {&b.input, &a.input};
  const auto rb = engine->register_batch(batch);
  ASSERT_EQ(rb.size(), 2u);
  EXPECT_TRUE(rb[1].T_cam_cloud.is_approx(ra.T_cam_cloud, 0.0));
}

TEST(GeometricEngine, InitialGuessAloneIsRefined) {
  const auto engine = engines::make_geometric_engine(test::refinement_only());
  auto smp = perturbed(scene(1), 30, 2, 2);
  // Start 0.8 m and 2 deg off the truth.
  smp.input.T_cam_cloud_init = Pose::from_yaw_y(2.0 * M_PI / 180, {0.5, 0, 0.6}) * smp.T_cam_cloud_gt;
  const auto r = run(*engine, smp.input);
  const auto e = geometry::pose_error(r.T_cam_cloud, smp.T_cam_cloud_gt);
  EXPECT_LT(e.rte_m, 0.8);
  EXPECT_LT(e.rre_geodesic_deg, 1.5);
}

// The edge term's contours placed as the scanner saw them (RegistrationInput::scanner_origin_cam_m). With an
// exact prior (the rendered depth) and the true pose as the start, only the edge term's own bias moves the
// camera: seen from a camera 0.27 m ahead of the LiDAR, the LiDAR's first background return beside an object
// lies inside the object's silhouette, which shrinks the projected contours and pulls the camera forward.
TEST(GeometricEngine, ScannerOriginRemovesTheEdgeTermsForwardBias) {
  engines::GeometricSettings with_origin = test::refinement_only();
  with_origin.depth_term_weight = 0.0;  // the edge term's own bias, which the depth term would dilute
  engines::GeometricSettings without = with_origin;
  without.edge_scanner_origin = false;
  const auto a = engines::make_geometric_engine(with_origin), b = engines::make_geometric_engine(without);
  double dz_with = 0, dz_without = 0;
  constexpr int kScenes = 8;
  for (std::uint64_t sc = 0; sc < kScenes; ++sc) {
    auto f = synth::make_synthetic_frame(data::derive_seed(5, {sc}));
    const data::PointCloud cam{f.T_cam_velo.apply(f.cloud_velo.xyz_m), f.cloud_velo.intensity};
    auto frame = data::make_protocol_frame("x", f.image, f.camera, exact_prior(f), cam,
                                           data::ProtocolSettings::kitti());
    frame.scanner_origin_cam_m = f.T_cam_velo.translation_m();
    auto smp = data::make_sample(frame, data::ProtocolSettings::kitti(), data::CropMode::kCentre, sc);
    ASSERT_TRUE(smp.ok());
    ASSERT_TRUE(smp->input.scanner_origin_cam_m.has_value());
    smp->input.T_cam_cloud_init = smp->T_cam_cloud_gt;
    // The predicted camera centre in the true camera's frame: the translation of (T_pred T_gt^-1)^-1.
    auto forward_m = [&](const engines::Engine& e) {
      return (run(e, smp->input).T_cam_cloud * smp->T_cam_cloud_gt.inverse()).inverse().translation_m().z();
    };
    dz_with += forward_m(*a) / kScenes;
    dz_without += forward_m(*b) / kScenes;
  }
  std::printf(
      "exact prior, from the truth: mean forward error %.3f m with the scanner origin, %.3f m without\n",
      dz_with, dz_without);
  EXPECT_LT(dz_with, dz_without - 0.04);
  EXPECT_LT(std::abs(dz_with), 0.05);
}

// The depth term of the final refinement (GeometricSettings::depth_term_weight), from the true pose on 8
// scenes: with only the simulated prior's smooth low-frequency field as its error it lowers the RTE (measured
// 0.061 -> 0.044 m: the field bends the lifted surface, which the ICP follows, while along the ray, in log
// depth, it is the scale field the refinement estimates), and with the full default prior the RRE (0.56 ->
// 0.24 deg).
TEST(GeometricEngine, DepthTermReducesTheRefinementError) {
  engines::GeometricSettings with_depth = test::refinement_only();
  engines::GeometricSettings without = with_depth;
  without.depth_term_weight = 0.0;
  ASSERT_GT(with_depth.depth_term_weight, 0.0);
  const auto a = engines::make_geometric_engine(with_depth), b = engines::make_geometric_engine(without);
  data::SimulatedPriorSettings field_only;
  field_only.global_scale_log_std = 0;
  field_only.noise_log_std_base = field_only.noise_log_std_per_m = 0;
  field_only.blob_log_bias = 0;
  field_only.edge_band_px = 0;
  field_only.unknown_log_std = 0;
  constexpr int kScenes = 8;
  double rte_with = 0, rte_without = 0, rre_with = 0, rre_without = 0;
  for (std::uint64_t sc = 0; sc < kScenes; ++sc) {
    auto f = synth::make_synthetic_frame(data::derive_seed(9, {sc}));
    const data::PointCloud cam{f.T_cam_velo.apply(f.cloud_velo.xyz_m), f.cloud_velo.intensity};
    for (bool full : {false, true}) {
      const auto prior =
          data::simulate_prior(f.depth_gt_m, full ? data::SimulatedPriorSettings{} : field_only,
                               data::derive_seed(10, {sc}))
              .prior;
      auto frame =
          data::make_protocol_frame("x", f.image, f.camera, prior, cam, data::ProtocolSettings::kitti());
      frame.scanner_origin_cam_m = f.T_cam_velo.translation_m();
      auto smp = data::make_sample(frame, data::ProtocolSettings::kitti(), data::CropMode::kCentre, sc);
      ASSERT_TRUE(smp.ok());
      smp->input.T_cam_cloud_init = smp->T_cam_cloud_gt;
      const auto ea = geometry::pose_error(run(*a, smp->input).T_cam_cloud, smp->T_cam_cloud_gt);
      const auto eb = geometry::pose_error(run(*b, smp->input).T_cam_cloud, smp->T_cam_cloud_gt);
      if (full) {
        rre_with += ea.rre_deg / kScenes;
        rre_without += eb.rre_deg / kScenes;
      } else {
        rte_with += ea.rte_m / kScenes;
        rte_without += eb.rte_m / kScenes;
      }
    }
  }
  std::printf(
      "from the truth: field-only prior RTE %.3f m with the depth term, %.3f m without; default prior "
      "RRE %.3f deg with, %.3f deg without\n",
      rte_with, rte_without, rre_with, rre_without);
  EXPECT_LT(rte_with, 0.85 * rte_without);
  EXPECT_LT(rre_with, 0.85 * rre_without);
}

// The PCL baseline works when the lifted surface is exact (scene and sample as `i = 0` of the same recipe:
// measured RTE 0.05 m), which shows its frames and transform direction are right; on the simulated prior it
// mostly fails (see README).
TEST(PclFpfhEngine, RecoversThePoseFromExactDepth) {
  auto engine = engines::make_engine("pcl-fpfh", {});
  ASSERT_TRUE(engine.ok());
  auto f = synth::make_synthetic_frame(data::derive_seed(7, {0}));
  const data::PointCloud cam{f.T_cam_velo.apply(f.cloud_velo.xyz_m), f.cloud_velo.intensity};
  const auto frame =
      data::make_protocol_frame("x", f.image, f.camera, exact_prior(f), cam, data::ProtocolSettings::kitti());
  auto s = data::make_sample(frame, data::ProtocolSettings::kitti(), data::CropMode::kCentre, 0);
  ASSERT_TRUE(s.ok());
  const auto r = run(**engine, s->input);
  ASSERT_TRUE(r.status.ok()) << r.status.error().message;
  const auto e = geometry::pose_error(r.T_cam_cloud, s->T_cam_cloud_gt);
  EXPECT_LT(e.rte_m, 0.5);
  EXPECT_LT(e.rre_deg, 1.5);
  EXPECT_GE(r.stages.size(), 3u);
  data::RegistrationInput no_prior = s->input;
  no_prior.prior = {};
  EXPECT_FALSE(run(**engine, no_prior).status.ok());
}

// Every prior model, the held-out one (dilated) included, on urban streets: the engine finds the pose and
// says so, and no wrong pose is confident. 8 scenes of --seed 13 per model (measured 2026-12-23 on its first
// 12: 12 of 12 correct and confident for each of the four).
TEST(GeometricEngine, EveryPriorModelOnUrbanStreets) {
  const auto engine = engines::make_geometric_engine({});
  for (const data::PriorModel model : data::all_prior_models()) {
    eval::SyntheticSourceOptions so;
    so.count = 8;
    so.seed = 13;
    so.prior_model = model;
    so.scene_family = synth::SceneFamily::kUrban;
    auto src = eval::make_synthetic_source(so);
    ASSERT_TRUE(src.ok()) << src.error().message;
    int successes = 0, confident_successes = 0;
    for (size_t i = 0; i < (*src)->size(); ++i) {
      auto smp = (*src)->sample(i);
      ASSERT_TRUE(smp.ok()) << smp.error().message;
      const auto r = run(*engine, smp->input);
      ASSERT_TRUE(r.status.ok()) << r.status.error().message;
      const auto e = geometry::pose_error(r.T_cam_cloud, smp->T_cam_cloud_gt);
      successes += e.success;
      confident_successes += e.success && r.confident;
      EXPECT_FALSE(!e.success && r.confident) << data::prior_model_name(model) << " sample " << i
                                              << ": confidently wrong, RTE " << e.rte_m << " m";
    }
    EXPECT_GE(successes, 7) << data::prior_model_name(model);
    EXPECT_GE(confident_successes, 6) << data::prior_model_name(model);
  }
}
