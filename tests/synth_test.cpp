#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>

#include "i2p/data/kitti.hpp"
#include "i2p/data/random.hpp"
#include "i2p/eval/harness.hpp"
#include "i2p/synth/dataset_writer.hpp"
#include "prior_stats.hpp"

using namespace i2p;
namespace fs = std::filesystem;

namespace {

const synth::SyntheticFrame& frame_for(std::uint64_t seed) {
  static std::map<std::uint64_t, synth::SyntheticFrame> cache;
  auto it = cache.find(seed);
  if (it == cache.end()) it = cache.emplace(seed, synth::make_synthetic_frame(seed)).first;
  return it->second;
}

double elevation_deg(const Eigen::Vector3f& p) {
  return std::atan2(p.z(), p.head<2>().norm()) * 180.0 / M_PI;
}

}  // namespace

TEST(Synth, DeterministicBySeed) {
  const auto a = synth::make_synthetic_frame(11), b = synth::make_synthetic_frame(11);
  const auto& c = frame_for(12);
  EXPECT_EQ(a.image.rgb, b.image.rgb);
  EXPECT_EQ(a.depth_gt_m.values, b.depth_gt_m.values);
  ASSERT_EQ(a.cloud_velo.size(), b.cloud_velo.size());
  EXPECT_TRUE(a.cloud_velo.xyz_m.isApprox(b.cloud_velo.xyz_m));
  EXPECT_EQ(a.prior.prior.depth_m.values, b.prior.prior.depth_m.values);
  EXPECT_TRUE(a.T_cam_velo.is_approx(b.T_cam_velo, 0));
  EXPECT_NE(a.image.rgb, c.image.rgb);
  EXPECT_NE(a.cloud_velo.size(), c.cloud_velo.size());
}

TEST(Synth, KittiSizedImageIntrinsicsAndScan) {
  for (std::uint64_t seed : {1, 2, 3}) {
    const auto& f = frame_for(seed);
    EXPECT_EQ(f.image.width, 1242);
    EXPECT_EQ(f.image.height, 375);
    EXPECT_NEAR(f.camera.fx, 721.5, 1.0);
    EXPECT_GE(f.cloud_velo.size(), 100000) << seed;
    EXPECT_LE(f.cloud_velo.size(), 135000) << seed;
    EXPECT_TRUE(f.cloud_velo.has_intensity());
    EXPECT_GE(f.cloud_velo.intensity.minCoeff(), 0.0f);
    EXPECT_LE(f.cloud_velo.intensity.maxCoeff(), 1.0f);
    EXPECT_LE(f.cloud_velo.xyz_m.colwise().norm().maxCoeff(), 120.2f);
    // Sky has no depth; the road in front of the car has.
    EXPECT_EQ(f.depth_gt_m.at(620, 0), 0.0f);
    EXPECT_GT(f.depth_gt_m.at(620, 370), 0.0f);
    // The mounting is KITTI's: the camera looks along the LiDAR's x axis, about 27 cm ahead of it.
    const Eigen::Vector3d cam_in_velo = f.T_cam_velo.inverse().translation_m();
    EXPECT_NEAR(cam_in_velo.x(), 0.27, 0.05);
    EXPECT_NEAR((f.T_cam_velo.rotation() * Eigen::Vector3d::UnitX()).z(), 1.0, 1e-3);
  }
}

// The 64 beams sit where an HDL-64E has them: 32 from +2.0 to -8.33 deg, 32 from -8.83 to -24.8 deg.
TEST(Synth, BeamsAndVerticalAngles) {
  const auto& f = frame_for(4);
  std::set<int> beams;  // elevations in 0.01 deg
  int upper = 0, lower = 0;
  for (Eigen::Index i = 0; i < f.cloud_velo.size(); ++i) {
    const double e = elevation_deg(f.cloud_velo.xyz_m.col(i));
    beams.insert(static_cast<int>(std::lround(e * 100)));
    (e > -8.6 ? upper : lower) += 1;
  }
  // Range noise moves points along their ray, so every beam keeps one elevation (up to float rounding).
  std::vector<int> b(beams.begin(), beams.end());
  std::vector<int> distinct;
  for (int v : b)
    if (distinct.empty() || v - distinct.back() > 5) distinct.push_back(v);
  ASSERT_EQ(distinct.size(), 64u);
  EXPECT_NEAR(distinct.front() / 100.0, -24.8, 0.05);
  EXPECT_NEAR(distinct.back() / 100.0, 2.0, 0.05);
  EXPECT_NEAR((distinct[63] - distinct[32]) / 100.0 / 31, 1.0 / 3.0, 0.01);  // upper block spacing
  EXPECT_NEAR((distinct[31] - distinct[0]) / 100.0 / 31, 0.515, 0.01);       // lower block spacing
  // The lower block looks at the nearby ground and returns more often than the upper one, as in KITTI.
  EXPECT_GT(lower, upper / 2);
}

// The scan, projected with the generated calibration, lands on the rendered depth.
TEST(Synth, ScanAgreesWithRenderedDepth) {
  for (std::uint64_t seed : {5, 6}) {
    const auto& f = frame_for(seed);
    const Eigen::Matrix3Xf cam = f.T_cam_velo.apply(f.cloud_velo.xyz_m);
    const auto proj = geometry::project_points(f.camera, cam, 1.0);
    int n = 0, agree = 0;
    std::vector<double> rel;
    for (Eigen::Index i = 0; i < cam.cols(); ++i) {
      if (!proj.valid[static_cast<size_t>(i)]) continue;
      const float d = f.depth_gt_m.at(static_cast<int>(std::lround(proj.uv(0, i))),
                                      static_cast<int>(std::lround(proj.uv(1, i))));
      ++n;
      // Range noise 2 cm, plus parallax between LiDAR and camera at occluding edges.
      if (d > 0 && std::abs(d - cam(2, i)) < 0.08 + 0.01 * cam(2, i)) ++agree;
      if (d > 0) rel.push_back(std::abs(d - cam(2, i)));
    }
    ASSERT_GT(n, 10000);
    EXPECT_GT(static_cast<double>(agree) / n, 0.93) << "seed " << seed;
    std::nth_element(rel.begin(), rel.begin() + static_cast<long>(rel.size() / 2), rel.end());
    EXPECT_LT(rel[rel.size() / 2], 0.03) << "median |LiDAR z - rendered depth| (m), seed " << seed;
  }
}

TEST(Synth, PriorStatisticsHoldOnGeneratedScenes) {
  std::vector<data::GridF> depths;
  for (std::uint64_t seed = 100; seed < 120; ++seed)
    depths.push_back(synth::make_synthetic_frame(seed).depth_gt_m);
  test::check_prior_levels(depths, depths, "generated scenes");
}

TEST(Synth, VarietyOfScenes) {
  std::set<std::string> styles;
  int repetitive = 0, low_texture = 0, junction = 0;
  for (std::uint64_t seed = 0; seed < 40; ++seed) {
    synth::SceneInfo info;
    const auto scene = synth::generate_scene(seed, &info);
    styles.insert(info.style);
    repetitive += info.repetitive;
    low_texture += info.low_texture;
    junction += info.junction;
    EXPECT_GT(info.primitives, 50);
  }
  EXPECT_EQ(styles.size(), 3u);
  EXPECT_GT(repetitive, 3);
  EXPECT_GT(low_texture, 3);
  EXPECT_GT(junction, 5);
}

// i2p-synth's layout reads back through the KITTI loaders unchanged, and the two evaluation routes
// (--data synthetic and --data kitti --prior npy on the written set) hand engines the same samples.
TEST(Synth, KittiLayoutRoundTripAndSameSamples) {
  const fs::path root = fs::temp_directory_path() / "i2p_synth_layout";
  fs::remove_all(root);
  const std::uint64_t seed = 21;
  for (int i = 0; i < 2; ++i) {
    const auto f = synth::make_synthetic_frame(data::derive_seed(seed, {static_cast<std::uint64_t>(i)}));
    ASSERT_TRUE(synth::write_kitti_frame(f, root, eval::synthetic_frame_id(static_cast<size_t>(i))).ok());
  }
  const auto f0 = synth::make_synthetic_frame(data::derive_seed(seed, {0}));
  auto ds = data::KittiDataset::open(root);
  ASSERT_TRUE(ds.ok()) << ds.error().message;
  ASSERT_EQ(ds->frames().size(), 2u);
  auto k0 = data::KittiDataset::load(ds->frames()[0]);
  ASSERT_TRUE(k0.ok()) << k0.error().message;
  EXPECT_EQ(k0->image.rgb, f0.image.rgb);
  EXPECT_TRUE(k0->cloud_velo.xyz_m.isApprox(f0.cloud_velo.xyz_m));
  EXPECT_TRUE(k0->T_cam_velo.is_approx(f0.T_cam_velo, 1e-9));
  EXPECT_NEAR(k0->camera.cx, f0.camera.cx, 1e-9);
  auto prior = data::load_depth_prior_npy(ds->frames()[0].depth_npy, ds->frames()[0].confidence_npy,
                                          data::ConfidenceKind::kUniDepthUncertainty);
  ASSERT_TRUE(prior.ok()) << prior.error().message;
  EXPECT_EQ(prior->depth_m.values, f0.prior.prior.depth_m.values);
  EXPECT_EQ(prior->confidence.values, f0.prior.prior.confidence.values);
  auto gt = data::read_npy(root / "training" / "depth_gt" / "000000.npy");
  ASSERT_TRUE(gt.ok());
  EXPECT_EQ(gt->values, f0.depth_gt_m.values);

  eval::SyntheticSourceOptions so;
  so.count = 2;
  so.perturbations = 2;
  so.seed = seed;
  eval::KittiSourceOptions ko;
  ko.root = root;
  ko.perturbations = 2;
  ko.seed = seed;
  ko.prior = eval::PriorSource::kNpy;
  auto synthetic = eval::make_synthetic_source(so);
  auto kitti = eval::make_kitti_source(ko);
  ASSERT_TRUE(synthetic.ok() && kitti.ok());
  ASSERT_EQ((*synthetic)->size(), (*kitti)->size());
  for (size_t i = 0; i < (*synthetic)->size(); ++i) {
    auto a = (*synthetic)->sample(i);
    auto b = (*kitti)->sample(i);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(a->input.id, b->input.id);
    EXPECT_EQ(a->input.image.rgb, b->input.image.rgb);
    EXPECT_TRUE(a->T_cam_cloud_gt.is_approx(b->T_cam_cloud_gt, 1e-12));
    EXPECT_TRUE(a->input.cloud.xyz_m.isApprox(b->input.cloud.xyz_m, 1e-6f));
    EXPECT_EQ(a->input.prior->confidence.values, b->input.prior->confidence.values);
    // The rig's scanner origin: from the simulated mounting, and from the calibration file written for it.
    ASSERT_TRUE(a->input.scanner_origin_cam_m && b->input.scanner_origin_cam_m);
    EXPECT_LT((*a->input.scanner_origin_cam_m - *b->input.scanner_origin_cam_m).norm(), 1e-5);
    EXPECT_NEAR(a->input.scanner_origin_cam_m->z(), -0.27, 0.05);  // the LiDAR sits behind the camera
  }
  fs::remove_all(root);
}

// --frames on synthetic data: the selected scenes' samples are those rows of the whole run.
TEST(SyntheticSource, FramesSelectScenesOfTheRun) {
  eval::SyntheticSourceOptions all;
  all.count = 3;
  all.perturbations = 2;
  all.seed = 4;
  eval::SyntheticSourceOptions some = all;
  some.frames = {"000002"};
  auto a = eval::make_synthetic_source(all);
  auto b = eval::make_synthetic_source(some);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ((*b)->size(), 2u);
  for (size_t p = 0; p < 2; ++p) {
    auto x = (*a)->sample(4 + p), y = (*b)->sample(p);
    ASSERT_TRUE(x.ok() && y.ok());
    EXPECT_EQ(x->input.id, y->input.id);
    EXPECT_EQ(y->frame_id, "000002");
    EXPECT_TRUE(x->T_cam_cloud_gt.is_approx(y->T_cam_cloud_gt, 1e-12));
    EXPECT_TRUE(x->input.cloud.xyz_m.isApprox(y->input.cloud.xyz_m, 0.0f));
  }
  for (const char* bad : {"000003", "12x", "-1"}) {
    some.frames = {bad};
    auto r = eval::make_synthetic_source(some);
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_NE(r.error().message.find(std::string("'") + bad + "' is not a synthetic scene id"),
              std::string::npos)
        << r.error().message;
  }
}
