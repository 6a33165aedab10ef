// The simulated UniDepth-like prior must be as hard as UniDepthV2 on KITTI (AbsRel 0.05..0.07, per-image
// scale error std >= 3 %), `poor` must double it, and its uncertainty must track the injected error.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>

#include "i2p/data/kitti.hpp"
#include "i2p/data/random.hpp"
#include "i2p/data/simulated_prior.hpp"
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
    const GridF d = densify_depth(s);
    // The densified map agrees with the LiDAR it came from.
    EXPECT_LT(abs_rel(d, s), 0.03) << ref.id;
    for (int k = 0; k < 10; ++k) {  // 10 priors per frame (different seeds in measure())
      dense.push_back(d);
      sparse.push_back(s);
    }
  }
  i2p::test::check_prior_levels(dense, sparse, "KITTI LiDAR");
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
