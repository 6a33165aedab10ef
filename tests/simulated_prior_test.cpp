// The simulated UniDepth-like prior must be as hard as UniDepthV2 on KITTI (AbsRel 0.05..0.07, per-image
// scale error std >= 3 %), `poor` must double it, and its uncertainty must track the injected error.
#include "i2p/data/simulated_prior.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>

#include "i2p/data/kitti.hpp"
#include "i2p/data/random.hpp"
#include "i2p/engines/surface_lifting.hpp"
#include "i2p/synth/generator.hpp"
#include "prior_stats.hpp"
#include "test_support.hpp"

using namespace i2p::data;
using i2p::geometry::PinholeCamera;

namespace {

const PinholeCamera kCam{721.5377, 721.5377, 609.5593, 172.854, 1242, 375};

// A dense street-like depth map by ray casting: ground 1.65 m below the camera, facades on both sides,
// a few boxes (cars), sky (0) above.
GridF street_depth(std::uint64_t seed) {
  Rng rng(seed);
  const double left = rng.uniform(4, 12), right = rng.uniform(4, 12), end = rng.uniform(40, 150);
  struct Box {
    Eigen::Vector3d lo, hi;
  };
  std::vector<Box> boxes;
  for (int k = 0; k < 6; ++k) {
    const double x = rng.uniform(-left + 1, right - 3), z = rng.uniform(5, 40);
    boxes.push_back({{x, 0.15, z}, {x + rng.uniform(1.6, 2.0), 1.65, z + rng.uniform(3.5, 4.8)}});
  }
  GridF d(kCam.width, kCam.height, 0.0f);
  for (int r = 0; r < kCam.height; ++r)
    for (int c = 0; c < kCam.width; ++c) {
      const Eigen::Vector3d ray = kCam.ray_unnormalised({c, r});  // z = 1, so t is the z-depth
      double t = 1e9;
      if (ray.y() > 1e-6) t = std::min(t, 1.65 / ray.y());
      if (ray.x() < -1e-6) t = std::min(t, left / -ray.x());
      if (ray.x() > 1e-6) t = std::min(t, right / ray.x());
      if (ray.y() > -0.25) t = std::min(t, end);  // the street's end,
      for (const auto& b : boxes) {
        double t0 = 0, t1 = 1e9;
        for (int a = 0; a < 3; ++a) {
          if (std::abs(ray[a]) < 1e-12) {
            if (0 < b.lo[a] || 0 > b.hi[a]) t0 = 1e9;
            continue;
          }
          double ta = b.lo[a] / ray[a], tb = b.hi[a] / ray[a];
          if (ta > tb) std::swap(ta, tb);
          t0 = std::max(t0, ta);
          t1 = std::min(t1, tb);
        }
        if (t0 <= t1 && t0 > 0) t = std::min(t, t0);
      }
      // Facades are 12 m high: above that is sky.
      const double y = ray.y() * t;
      if (t < 1e8 && y > -12) d.at(c, r) = static_cast<float>(t);
    }
  return d;
}

}  // namespace

TEST(SimulatedPrior, StatisticsOnDenseScenes) {
  std::vector<GridF> depths;
  for (std::uint64_t s = 0; s < 40; ++s) depths.push_back(street_depth(s));
  i2p::test::check_prior_levels(depths, depths, "dense street scenes");
}

TEST(PriorModels, EachModelIsAsHardAsANetworkAndPoorDoublesIt) {
  std::vector<GridF> depths;
  for (std::uint64_t s = 100; s < 120; ++s) depths.push_back(street_depth(s));
  for (PriorModel m : all_prior_models())
    if (m != PriorModel::kLayered)
      i2p::test::check_prior_levels(depths, depths, "dense street scenes", 0.07, m);
  EXPECT_EQ(parse_prior_model("lowres").value(), PriorModel::kLowRes);
  EXPECT_EQ(parse_prior_model("dilated").value(), PriorModel::kDilated);
  EXPECT_FALSE(parse_prior_model("midas").ok());
}

TEST(SimulatedPrior, StatisticsOnKittiLidar) {
  I2P_REQUIRE_KITTI();
  auto ds = KittiDataset::open(i2p::test::kitti_root());
  ASSERT_TRUE(ds.ok());
  std::vector<GridF> dense, sparse;
  for (const auto& ref : ds->frames()) {
    auto f = KittiDataset::load(ref);
    ASSERT_TRUE(f.ok());
    const PointCloud cam{f->T_cam_velo.apply(f->cloud_velo.xyz_m), {}};
    const GridF s = sparse_lidar_depth(cam, f->camera);
    EXPECT_LE(median_gap_px(s, true), kSparseRowGapPx) << ref.id;  // KITTI's scans take the dense path
    const GridF d = densify_depth(s);
    // The densified map agrees with the LiDAR it came from.
    EXPECT_LT(abs_rel(d, s), 0.03) << ref.id;
    for (int k = 0; k < 10; ++k) {  // 10 priors per frame (different seeds in measure())
      dense.push_back(d);
      sparse.push_back(s);
    }
  }
  i2p::test::check_prior_levels(dense, sparse, "KITTI LiDAR");
  for (PriorModel m : all_prior_models())
    if (m != PriorModel::kLayered) i2p::test::check_prior_levels(dense, sparse, "KITTI LiDAR", 0.07, m);
}

TEST(SimulatedPrior, DeterministicValidAndLabelled) {
  const GridF d = street_depth(3);
  const auto a = simulate_prior(d, {}, 5), b = simulate_prior(d, {}, 5), c = simulate_prior(d, {}, 6);
  EXPECT_EQ(a.prior.depth_m.values, b.prior.depth_m.values);
  EXPECT_EQ(a.uncertainty.values, b.uncertainty.values);
  EXPECT_NE(a.prior.depth_m.values, c.prior.depth_m.values);
  EXPECT_TRUE(a.prior.simulated);
  for (size_t i = 0; i < d.size(); ++i) {
    ASSERT_GT(a.prior.depth_m.values[i], 0);  // a network predicts everywhere, sky included
    ASSERT_TRUE(a.prior.confidence.values[i] >= 0 && a.prior.confidence.values[i] <= 1);
    ASSERT_TRUE(a.uncertainty.values[i] >= 3.4e-4f && a.uncertainty.values[i] <= 2981);
  }
  // Sky (no true depth) is among the least confident pixels.
  double sky = 0, ground = 0;
  int ns = 0, ng = 0;
  for (size_t i = 0; i < d.size(); ++i) {
    if (d.values[i] == 0) {
      sky += a.prior.confidence.values[i];
      ++ns;
    } else {
      ground += a.prior.confidence.values[i];
      ++ng;
    }
  }
  ASSERT_GT(ns, 0);
  EXPECT_LT(sky / ns, 0.5 * ground / ng);
  EXPECT_TRUE(parse_prior_level("poor").ok());
  EXPECT_FALSE(parse_prior_level("bad").ok());
}

namespace {

// The prior's pixel noise as the geometric engine measures it (LiftedSurface::pixel_noise_log) at the paper's
// nuScenes input: the full-size prior scaled by 0.2 and centre-cropped to 320x160.
double protocol_pixel_noise(const DepthPrior& full, const PinholeCamera& cam) {
  RegistrationInput in;
  in.prior = crop_prior(resize_prior(full, 320, 180), 0, 10, 320, 160);
  in.camera = cam.scaled_to(320, 180).cropped(0, 10, 320, 160);
  in.image = ImageRgb8{320, 160, std::vector<std::uint8_t>(320 * 160 * 3, 128)};
  return i2p::engines::lift_surface(in, {}).pixel_noise_log;
}

}  // namespace

// A 32-beam scan (nuScenes' HDL-32E) seen by a 1600x900 camera: its rows lie far apart in the image. The
// densified map must agree with the rendered truth, the prior simulated from it must be about as smooth as
// one simulated from the truth (a network's maps are smooth on surfaces; a nearest-filled sparse scan is a
// staircase), and it must keep the statistics above.
TEST(SimulatedPrior, StatisticsOnSparse32BeamScans) {
  const PinholeCamera cam{1266.417, 1266.417, 816.267, 491.507, 1600, 900};
  Eigen::Matrix3d R;  // camera x right, y down, z forward in the world's x forward, y left, z up
  R << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  const i2p::geometry::Pose T_world_cam(R, Eigen::Vector3d(1.7, 0, 1.51));
  const i2p::geometry::Pose T_world_lidar(
      Eigen::Quaterniond(Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitZ())),
      Eigen::Vector3d(0.99, 0, 1.84));
  const auto settings = SimulatedPriorSettings::for_level(PriorLevel::kDefault);
  std::vector<GridF> dense, sparse;
  double rel_sum = 0;
  for (std::uint64_t seed = 300; seed < 304; ++seed) {
    const auto scene = i2p::synth::generate_scene(seed);
    ImageRgb8 image;
    GridF truth;
    i2p::synth::render_camera(scene, cam, T_world_cam, {0.3f, 0.2f, 0.9f}, 0, seed, image, truth);
    const auto scan =
        i2p::synth::simulate_scan(scene, i2p::synth::LidarSettings::hdl32e(), T_world_lidar, seed);
    const PointCloud cloud_cam{(T_world_cam.inverse() * T_world_lidar).apply(scan.xyz_m), {}};
    const GridF s = sparse_lidar_depth(cloud_cam, cam);
    EXPECT_GT(median_gap_px(s, true), kSparseRowGapPx) << "seed " << seed;
    const GridF d = densify_depth(s);
    const double rel = abs_rel(d, truth);
    const double noise = protocol_pixel_noise(simulate_prior(d, settings, seed).prior, cam);
    const double noise_truth = protocol_pixel_noise(simulate_prior(truth, settings, seed).prior, cam);
    std::printf(
        "seed %llu: row gap %d px, densified AbsRel %.4f against the rendered depth, prior pixel noise %.4f "
        "(from the "
        "truth %.4f)\n",
        static_cast<unsigned long long>(seed), median_gap_px(s, true), rel, noise, noise_truth);
    rel_sum += rel;
    EXPECT_LT(noise, 1.2 * noise_truth) << "seed " << seed;
    for (int k = 0; k < 4; ++k) {
      dense.push_back(d);
      sparse.push_back(s);
    }
  }
  EXPECT_LT(rel_sum / 4, 0.06);
  // The 32-beam scans reach farther than KITTI's (beams up to +10.7 deg see facades 40-80 m away) and the
  // error model grows with depth, so the default level's AbsRel against them may run above KITTI's 0.07.
  i2p::test::check_prior_levels(dense, sparse, "32-beam LiDAR", 0.09);
}
