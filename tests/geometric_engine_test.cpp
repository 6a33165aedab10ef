// The geometric engine on synthetic scenes: recovered poses from chosen perturbations (headings near +-180
// deg, translations at the protocol's limits), degenerate inputs, determinism.
#include "i2p/engines/geometric_engine.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>

#include "geometric_test_settings.hpp"
#include "i2p/data/random.hpp"
#include "i2p/data/simulated_prior.hpp"
#include "i2p/eval/harness.hpp"
#include "i2p/geometry/metrics.hpp"
#include "i2p/synth/generator.hpp"
#include "test_support.hpp"

using namespace i2p;
using geometry::Pose;

namespace {

struct Fixture {
  data::ProtocolFrame frame;
  data::Sample base;  // one protocol sample of the frame; its cloud is re-perturbed below
};

const Fixture& scene(std::uint64_t index) {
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
data::Sample perturbed(const Fixture& fx, double yaw_deg, double tx, double tz) {
  data::Sample s = fx.base;
  const Pose P = Pose::from_yaw_y(yaw_deg * M_PI / 180.0, {tx, 0, tz});
  const Eigen::Matrix3Xf cloud_cam = fx.base.T_cam_cloud_gt.apply(fx.base.input.cloud.xyz_m);
  s.input.cloud.xyz_m = P.apply(cloud_cam);
  s.T_cam_cloud_gt = P.inverse();
  return s;
}

// The rendered depth as the prior, fully confident where there is a surface (no prior error at all).
data::DepthPrior exact_prior(const synth::SyntheticFrame& f) {
  data::DepthPrior exact;
  exact.depth_m = f.depth_gt_m;
  exact.confidence = data::GridF(f.depth_gt_m.width, f.depth_gt_m.height, 1.0f);
  for (size_t k = 0; k < exact.depth_m.size(); ++k)
    if (exact.depth_m.values[k] <= 0) exact.confidence.values[k] = 0;
  return exact;
}

// A named figure of the result's diagnostics, or NaN when it is missing.
double diagnostic(const engines::RegistrationResult& r, const std::string& name) {
  for (const auto& [n, v] : r.diagnostics)
    if (n == name) return v;
  return std::numeric_limits<double>::quiet_NaN();
}

engines::RegistrationResult run(const engines::Engine& e, const data::RegistrationInput& in) {
  const data::RegistrationInput* p = &in;
  auto r = e.register_batch({&p, 1});
  EXPECT_EQ(r.size(), 1u);
  return r[0];
}

}  // namespace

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

// The stage tests below use cases found with the engine of 2026-12-14 (the ICP's error model at
// prior_sigma_rel = 0.06, LiDAR normals from 10 neighbours without the scan-ring test, the rescue's slides of
// 3 and 6 m each screened in full, no slide check, a final refinement of 10 steps on 2000 ICP points without
// the depth term, no corridor search or axis climb), where the ICP ends where the stage is needed; with
// today's defaults most of them no longer do. Each test compares the stage off and on in that configuration.
namespace {
engines::GeometricSettings earlier_engine() {
  engines::GeometricSettings s;
  s.prior_sigma_rel = 0.06;
  s.normal_neighbours = 10;
  s.normal_min_ratio = 0.0;
  s.rescue_starts = 8;
  s.rescue_slides = 4;
  s.rescue_slide_m = 3.0;
  s.rescue_quick_slack = -1.0;
  s.slide_check_below = 0.0;
  s.depth_term_weight = 0.0;
  s.edge_iterations = 10;
  s.icp_points = 2000;
  s.corridor_starts = 0;
  s.axis_climb_m = 0;
  return s;
}

// Whether the result ran the named stage (its stages_us entry).
bool has_stage(const engines::RegistrationResult& r, const std::string& stage) {
  return std::any_of(r.stages.begin(), r.stages.end(), [&](const auto& st) { return st.stage == stage; });
}

// Synthetic scene `frame` as i2p-eval --data synthetic --count `count` --seed `seed` draws it.
Result<data::Sample> synthetic_scene(const std::string& frame, std::uint64_t seed, int count) {
  eval::SyntheticSourceOptions so;
  so.count = count;
  so.frames = {frame};
  so.seed = seed;
  auto synthetic = eval::make_synthetic_source(so);
  if (!synthetic.ok()) return synthetic.error();
  return (*synthetic)->sample(0);
}

// One frame of the bench's KITTI set (i2p-eval --data kitti --perturbations 50 --seed 7).
Result<std::unique_ptr<eval::SampleSource>> kitti_bench_frame(const std::string& frame) {
  eval::KittiSourceOptions o;
  o.root = test::kitti_root();
  o.frames = {frame};
  o.perturbations = 50;
  o.seed = 7;
  return eval::make_kitti_source(o);
}
}  // namespace

// The rescue stage: from a start slid metres along the optical axis (the ICP stays 1.7-2.2 m off on scene 1's
// street, and the prior disagrees), the slid starts it screens find the truth; when the prior agrees with the
// winner (scene 2) it does not run at all.
TEST(GeometricEngine, RescueFindsTheSlideTheIcpMissed) {
  engines::GeometricSettings no_rescue = earlier_engine();
  no_rescue.global_search = false;
  no_rescue.rescue_starts = 0;
  engines::GeometricSettings with_rescue = no_rescue;
  with_rescue.rescue_starts = earlier_engine().rescue_starts;
  for (double slide_m : {-4.5, -3.0}) {
    auto smp = perturbed(scene(1), 30, 2, 2);
    // The camera moved back by |slide_m| along its axis: camera-frame points move by -slide_m along z.
    smp.input.T_cam_cloud_init =
        Pose(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, -slide_m)) * smp.T_cam_cloud_gt;
    const auto before = run(*engines::make_geometric_engine(no_rescue), smp.input);
    const auto e0 = geometry::pose_error(before.T_cam_cloud, smp.T_cam_cloud_gt);
    EXPECT_GT(e0.rte_m, 1.5) << "slide " << slide_m << ": the case no longer needs the rescue";
    EXPECT_FALSE(before.confident);
    EXPECT_FALSE(has_stage(before, "rescue"));
    const auto after = run(*engines::make_geometric_engine(with_rescue), smp.input);
    const auto e1 = geometry::pose_error(after.T_cam_cloud, smp.T_cam_cloud_gt);
    EXPECT_TRUE(has_stage(after, "rescue"));
    EXPECT_LT(e1.rte_m, 0.5) << "slide " << slide_m;
    EXPECT_LT(e1.rre_geodesic_deg, 1.0) << "slide " << slide_m;
    EXPECT_TRUE(after.confident);
  }
  auto smp = perturbed(scene(2), 30, 2, 2);
  smp.input.T_cam_cloud_init =
      Pose(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 3.0)) * smp.T_cam_cloud_gt;
  const auto r = run(*engines::make_geometric_engine(with_rescue), smp.input);
  EXPECT_TRUE(r.confident);
  EXPECT_FALSE(has_stage(r, "rescue")) << "the prior agreed with the winner: no rescue needed";
}

// The rescue's turned starts, on the real frame that needs them: KITTI 000000 (a facade seen head-on), where
// the screening ICP stops about 4-5 deg off in heading. Two perturbations of i2p-eval --seed 7 that end
// turned without them (RRE 5.9 deg, not confident) and within tolerance with them (1.0-1.1 deg).
TEST(GeometricEngine, RescueTurnsAFacadeBackOnKitti) {
  I2P_REQUIRE_KITTI();
  auto src = kitti_bench_frame("000000");
  ASSERT_TRUE(src.ok()) << src.error().message;
  engines::GeometricSettings no_turn = earlier_engine();
  no_turn.rescue_yaw_deg = 0;
  no_turn.rescue_peaks = 0;  // the wider rescue finds sample 25's heading too
  const auto without = engines::make_geometric_engine(no_turn),
             with = engines::make_geometric_engine(earlier_engine());
  for (size_t k : {12u, 25u}) {
    auto smp = (*src)->sample(k);
    ASSERT_TRUE(smp.ok()) << smp.error().message;
    const auto before = geometry::pose_error(run(*without, smp->input).T_cam_cloud, smp->T_cam_cloud_gt);
    EXPECT_GT(before.rre_deg, 5.0) << "sample " << k << ": the case no longer needs the turned starts";
    const auto r = run(*with, smp->input);
    const auto after = geometry::pose_error(r.T_cam_cloud, smp->T_cam_cloud_gt);
    EXPECT_TRUE(after.success) << "sample " << k << ": RTE " << after.rte_m << " m, RRE " << after.rre_deg
                               << " deg";
    EXPECT_LT(after.rre_deg, 3.0) << "sample " << k;
  }
}

namespace {
// Today's defaults with the rescue of 2026-12-14 (slides of 3 and 6 m, 8 starts) and no axis climb, which
// leaves KITTI 000001's hedged road 1-1.9 m back (the climb, which runs last, brings some of it closer).
engines::GeometricSettings long_rescue_slides() {
  engines::GeometricSettings s;
  s.axis_climb_m = 0;
  s.rescue_slide_m = 3.0;
  s.rescue_slides = 4;  // 3 and 6 m
  s.rescue_starts = 8;
  return s;
}
}  // namespace

// The rescue's short slides (1.5 m, then 3 and 6), with today's defaults: on KITTI frame 000001 (a straight
// road between hedges) the ICP stops 1-1.9 m off (turned ~2 deg, 1.2 m back) where the prior agrees
// 0.64-0.69; the rescue's slides of 3 and 6 m alone leave it there (flagged), a 1.5 m slide reaches the
// truth's basin.
TEST(GeometricEngine, RescueShortSlideReachesTheTruthOnKitti) {
  I2P_REQUIRE_KITTI();
  auto src = kitti_bench_frame("000001");
  ASSERT_TRUE(src.ok()) << src.error().message;
  engines::GeometricSettings long_slides = long_rescue_slides();
  long_slides.corridor_starts = 0;  // the corridor search finds these too (CorridorSearch.*)
  const auto before_engine = engines::make_geometric_engine(long_slides),
             engine = engines::make_geometric_engine();
  for (size_t k : {13u, 41u}) {
    auto smp = (*src)->sample(k);
    ASSERT_TRUE(smp.ok()) << smp.error().message;
    const auto before = run(*before_engine, smp->input);
    EXPECT_GT(geometry::pose_error(before.T_cam_cloud, smp->T_cam_cloud_gt).rte_m, 1.0)
        << "sample " << k << ": the case no longer needs the short slides";
    // The rescue's trigger (the prior doubts the winner). The flag calls these 1-1.8 m results successes.
    EXPECT_LT(before.agreement.value_or(1.0), long_slides.min_agreement) << "sample " << k;
    const auto r = run(*engine, smp->input);
    const auto e = geometry::pose_error(r.T_cam_cloud, smp->T_cam_cloud_gt);
    EXPECT_LT(e.rte_m, 0.7) << "sample " << k << ": RRE " << e.rre_deg << " deg";
    EXPECT_TRUE(r.confident) << "sample " << k;
  }
}

// The corridor search (GeometricSettings::corridor_*) on the same real road between hedges: with the rescue's
// slides of 3 and 6 m only, the pose stays 1-1.9 m back; the prior's agreement profile along the axis peaks
// at the truth, and the search alone goes there, confidently (the prior agrees clearly more there).
TEST(CorridorSearch, ReachesTheTruthOnKittisHedgedRoad) {
  I2P_REQUIRE_KITTI();
  auto src = kitti_bench_frame("000001");
  ASSERT_TRUE(src.ok()) << src.error().message;
  const engines::GeometricSettings with = long_rescue_slides();
  engines::GeometricSettings without = with;
  without.corridor_starts = 0;
  for (size_t k : {13u, 41u}) {
    auto smp = (*src)->sample(k);
    ASSERT_TRUE(smp.ok()) << smp.error().message;
    const auto before = run(*engines::make_geometric_engine(without), smp->input);
    EXPECT_GT(geometry::pose_error(before.T_cam_cloud, smp->T_cam_cloud_gt).rte_m, 1.0)
        << "sample " << k << ": the case no longer needs the corridor search";
    const auto r = run(*engines::make_geometric_engine(with), smp->input);
    const auto e = geometry::pose_error(r.T_cam_cloud, smp->T_cam_cloud_gt);
    EXPECT_LT(e.rte_m, 0.7) << "sample " << k << ": RRE " << e.rre_deg << " deg";
    EXPECT_TRUE(r.confident) << "sample " << k;
    EXPECT_GT(r.agreement.value_or(0.0), before.agreement.value_or(1.0)) << "sample " << k;
  }
}

// The slide check (GeometricSettings::slide_check_below), with today's defaults: on synthetic scene 000032 of
// i2p-eval --seed 7 the ICP settles 2.4 m along the street where the prior still agrees (0.81, confident, so
// the rescue does not run); the winner slid back finds the truth, which the prior agrees with more.
TEST(GeometricEngine, SlideCheckFindsTheTruthAlongTheStreet) {
  auto smp = synthetic_scene("000032", 7, 200);
  ASSERT_TRUE(smp.ok()) << smp.error().message;
  engines::GeometricSettings off;
  off.slide_check_below = 0;
  const auto before = run(*engines::make_geometric_engine(off), smp->input);
  const auto e0 = geometry::pose_error(before.T_cam_cloud, smp->T_cam_cloud_gt);
  EXPECT_GT(e0.rte_m, 2.0) << "the case no longer needs the slide check";
  EXPECT_TRUE(before.confident);
  EXPECT_FALSE(has_stage(before, "slide_check"));
  const auto r = run(*engines::make_geometric_engine(), smp->input);
  const auto e = geometry::pose_error(r.T_cam_cloud, smp->T_cam_cloud_gt);
  EXPECT_TRUE(has_stage(r, "slide_check"));
  EXPECT_LT(e.rte_m, 0.5) << "RRE " << e.rre_deg << " deg";
  EXPECT_TRUE(r.confident);
  EXPECT_GT(r.agreement, before.agreement);
}

// The axis climb (GeometricSettings::axis_climb_m): on rural roads, started only from the
// truth slid 2.5 m along the optical axis (no search stage), some refined poses stay metres off; refined
// again from the 1 m slide the prior agrees with more, they come closer, and none moves away. Without it the
// test fails (the two engines then agree).
TEST(GeometricEngine, AxisClimbMovesANearMissTowardsThePriorsPeak) {
  eval::SyntheticSourceOptions so;
  so.count = 8;
  so.seed = 99;
  so.scene_family = synth::SceneFamily::kRural;
  auto source = eval::make_synthetic_source(so);
  ASSERT_TRUE(source.ok()) << source.error().message;
  engines::GeometricSettings climb = test::refinement_only();
  climb.axis_climb_m = 1.0;  // refinement_only() switched it off
  const auto with = engines::make_geometric_engine(climb);
  const auto without = engines::make_geometric_engine(test::refinement_only());
  double sum_with = 0, sum_without = 0;
  int closer = 0, further = 0;
  std::string errors;
  for (size_t k = 0; k < 8; ++k) {
    auto smp = (*source)->sample(k);
    ASSERT_TRUE(smp.ok());
    const double d = k % 2 ? 2.5 : -2.5;  // the camera moved d m along its optical axis
    smp->input.T_cam_cloud_init =
        Pose(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, -d)) * smp->T_cam_cloud_gt;
    const double a = geometry::pose_error(run(*with, smp->input).T_cam_cloud, smp->T_cam_cloud_gt).rte_m;
    const double b = geometry::pose_error(run(*without, smp->input).T_cam_cloud, smp->T_cam_cloud_gt).rte_m;
    errors += "\nrural " + std::to_string(k) + ": " + std::to_string(a) + " m with the climb, " +
              std::to_string(b) + " m without";
    sum_with += a;
    sum_without += b;
    closer += a < b - 0.3;
    further += a > b + 0.3;
  }
  EXPECT_LT(sum_with, sum_without - 1.0) << errors;
  EXPECT_GT(closer, further) << errors;
}

// The wider rescue (GeometricSettings::rescue_peaks): where neither the candidates nor the rescue's starts
// hold the truth (the global search ranked its heading below the first six peaks), the search's next peaks
// do. Synthetic scene 000011 of i2p-eval --seed 11 (5.3 m / 6.4 deg off without them), and on KITTI two
// samples of
// --seed 7: 000000 #29 (148 deg off) and 000001 #29 (2.2 m off). Without them each ends flagged.
namespace {
void expect_wider_rescue_recovers(const data::Sample& smp, const std::string& what) {
  engines::GeometricSettings narrow = earlier_engine();
  narrow.rescue_peaks = 0;
  const auto before = run(*engines::make_geometric_engine(narrow), smp.input);
  EXPECT_FALSE(geometry::pose_error(before.T_cam_cloud, smp.T_cam_cloud_gt).success)
      << what << ": the case no longer needs the wider rescue";
  // The rescue's trigger (the prior doubts the winner); the flag may still pass a near miss (KITTI 000001 #29
  // ends 2.2 m off, confident).
  EXPECT_LT(before.agreement.value_or(1.0), narrow.min_agreement) << what;
  EXPECT_FALSE(has_stage(before, "rescue_peaks")) << what;
  const auto r = run(*engines::make_geometric_engine(earlier_engine()), smp.input);
  const auto e = geometry::pose_error(r.T_cam_cloud, smp.T_cam_cloud_gt);
  EXPECT_TRUE(has_stage(r, "rescue_peaks")) << what;
  EXPECT_TRUE(e.success) << what << ": RTE " << e.rte_m << " m, RRE " << e.rre_deg << " deg";
}
}  // namespace

TEST(GeometricEngine, WiderRescueTriesTheSearchsNextPeaks) {
  auto smp = synthetic_scene("000011", 11, 12);
  ASSERT_TRUE(smp.ok()) << smp.error().message;
  expect_wider_rescue_recovers(*smp, "synthetic 000011");
}

TEST(GeometricEngine, WiderRescueTriesTheSearchsNextPeaksOnKitti) {
  I2P_REQUIRE_KITTI();
  for (const std::string frame : {"000000", "000001"}) {
    auto src = kitti_bench_frame(frame);
    ASSERT_TRUE(src.ok()) << src.error().message;
    auto k = (*src)->sample(29);
    ASSERT_TRUE(k.ok()) << k.error().message;
    expect_wider_rescue_recovers(*k, "KITTI " + frame + " #29");
  }
}

// The turn check (GeometricSettings::turn_check_vif): on KITTI 000000 (a facade seen head-on, whose tilt the
// scale field absorbs) the winner of sample #13 of --seed 7 stays 5.9 deg off in heading while the prior
// agrees with it, so the rescue does not run; the turned starts screened anyway bring it back.
TEST(GeometricEngine, TurnCheckTurnsAConfidentFacadeBackOnKitti) {
  I2P_REQUIRE_KITTI();
  auto src = kitti_bench_frame("000000");
  ASSERT_TRUE(src.ok()) << src.error().message;
  auto smp = src.value()->sample(13);
  ASSERT_TRUE(smp.ok()) << smp.error().message;
  engines::GeometricSettings off = earlier_engine();
  off.turn_check_vif = 1e9;
  const auto before = run(*engines::make_geometric_engine(off), smp->input);
  EXPECT_GT(geometry::pose_error(before.T_cam_cloud, smp->T_cam_cloud_gt).rre_deg, 5.0)
      << "the case no longer needs the turn check";
  // The prior agrees with the wrong pose, so the rescue does not run (the flag calls it not confident).
  ASSERT_TRUE(before.agreement.has_value());
  EXPECT_GE(*before.agreement, off.min_agreement);
  const auto r = run(*engines::make_geometric_engine(earlier_engine()), smp->input);
  EXPECT_TRUE(has_stage(r, "turn_check"));
  const auto e = geometry::pose_error(r.T_cam_cloud, smp->T_cam_cloud_gt);
  EXPECT_TRUE(e.success) << "RTE " << e.rte_m << " m, RRE " << e.rre_deg << " deg";
  EXPECT_LT(e.rre_deg, 3.0);
}
