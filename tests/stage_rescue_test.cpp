// The geometric engine's start-finding stages alone (rescues, slide, turn and corridor checks, the axis
// climb), each off and on, on synthetic scenes and the shared KITTI frames.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>

#include "geometric_test_scenes.hpp"
#include "geometric_test_settings.hpp"
#include "i2p/data/random.hpp"
#include "i2p/data/simulated_prior.hpp"
#include "i2p/engines/geometric_engine.hpp"
#include "i2p/eval/harness.hpp"
#include "i2p/geometry/metrics.hpp"
#include "i2p/synth/generator.hpp"
#include "test_support.hpp"

using namespace i2p;
using geometry::Pose;
using test::perturbed;
using test::run;
using test::scene;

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

// The scaled rescue (GeometricSettings::rescue_scale_step): where the verdict is not confident, the global
// search at the surface's scales 1 -+ the step finds the start the search at scale 1 ranked nowhere. Three
// suburban scenes of i2p-eval --data synthetic --scene suburban --prior-model tilt-haze --count 100 --seed
// 4242 (a fit seed): without it each ends 4-40 m off and not confident; with it each is correct. A result
// that was confident without it is left as it was (the stage runs only after a verdict of not confident).
TEST(GeometricEngine, ScaledRescueSearchesAtTheSurfacesOtherScales) {
  eval::SyntheticSourceOptions so;
  so.count = 100;
  so.seed = 4242;
  so.scene_family = synth::SceneFamily::kSuburban;
  so.prior_model = data::PriorModel::kTiltHaze;
  engines::GeometricSettings off;
  off.rescue_scale_step = 0;
  const auto plain = engines::make_geometric_engine(off);
  const auto scaled = engines::make_geometric_engine({});
  engines::GeometricSettings never_confident;
  never_confident.flag_rescued_margin = -1;
  const auto never = engines::make_geometric_engine(never_confident);
  for (const std::string frame : {"000066", "000085", "000093", "000001"}) {
    so.frames = {frame};
    auto src = eval::make_synthetic_source(so);
    ASSERT_TRUE(src.ok()) << src.error().message;
    auto smp = (*src)->sample(0);
    ASSERT_TRUE(smp.ok()) << smp.error().message;
    const auto before = run(*plain, smp->input);
    const auto after = run(*scaled, smp->input);
    EXPECT_FALSE(has_stage(before, "rescue_scaled")) << frame;
    if (frame == "000001") {  // the control, confident without the stage: left alone
      EXPECT_TRUE(before.confident);
      EXPECT_FALSE(has_stage(after, "rescue_scaled")) << frame;
      EXPECT_LT(geometry::pose_error(after.T_cam_cloud, before.T_cam_cloud).rte_m, 1e-9) << frame;
      continue;
    }
    EXPECT_FALSE(geometry::pose_error(before.T_cam_cloud, smp->T_cam_cloud_gt).success)
        << frame << ": the case no longer needs the scaled rescue";
    EXPECT_TRUE(has_stage(after, "rescue_scaled")) << frame;
    const auto e = geometry::pose_error(after.T_cam_cloud, smp->T_cam_cloud_gt);
    EXPECT_TRUE(e.success) << frame << ": RTE " << e.rte_m << " m, RRE " << e.rre_deg << " deg";
    // A rescued pose is marked, and confident only where its verdict at flag_rescued_margin passed.
    const double mark = test::diagnostic(after, "scale_rescued");
    EXPECT_GE(mark, 1.0) << frame;
    EXPECT_EQ(after.confident, mark == 2.0) << frame;
    // Under a negative margin the same pose comes back never confident.
    const auto strict = run(*never, smp->input);
    EXPECT_LT(geometry::pose_error(strict.T_cam_cloud, after.T_cam_cloud).rte_m, 1e-9) << frame;
    EXPECT_FALSE(strict.confident) << frame;
    EXPECT_EQ(strict.reason, engines::UncertainReason::kPriorDisagrees) << frame;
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
