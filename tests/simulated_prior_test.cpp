// The simulated UniDepth-like prior must be as hard as UniDepthV2 on KITTI (AbsRel 0.05..0.07, per-image
// scale error std >= 3 %), `poor` must double it, and its uncertainty must track the injected error.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>

#include "i2p/data/kitti.hpp"
#include "i2p/data/random.hpp"
#include "i2p/data/simulated_prior.hpp"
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

double spearman(std::vector<double> a, std::vector<double> b) {
  auto ranks = [](const std::vector<double>& v) {
    std::vector<size_t> idx(v.size());
    std::iota(idx.begin(), idx.end(), 0);
    std::sort(idx.begin(), idx.end(), [&](size_t i, size_t j) { return v[i] < v[j]; });
    std::vector<double> r(v.size());
    for (size_t k = 0; k < idx.size(); ++k) r[idx[k]] = static_cast<double>(k);
    return r;
  };
  const auto ra = ranks(a), rb = ranks(b);
  const double n = static_cast<double>(a.size()), mean = (n - 1) / 2;
  double num = 0, da = 0, db = 0;
  for (size_t i = 0; i < ra.size(); ++i) {
    num += (ra[i] - mean) * (rb[i] - mean);
    da += (ra[i] - mean) * (ra[i] - mean);
    db += (rb[i] - mean) * (rb[i] - mean);
  }
  return num / std::sqrt(da * db);
}

struct Stats {
  double abs_rel = 0;        // mean over images
  double log_scale_std = 0;  // std over images of median(log(pred / true))
  double uncertainty_rank_corr = 0;  // mean over images of Spearman(uncertainty, |log error - median|)
};

// `truths` are the true depths to compare with; `inputs` what the simulator starts from.
Stats measure(const std::vector<GridF>& inputs, const std::vector<GridF>& truths, PriorLevel level) {
  Stats s;
  std::vector<double> scales;
  for (size_t i = 0; i < inputs.size(); ++i) {
    const auto sim = simulate_prior(inputs[i], SimulatedPriorSettings::for_level(level), 1000 + i);
    s.abs_rel += abs_rel(sim.prior.depth_m, truths[i]);
    std::vector<double> logerr, unc;
    for (size_t k = 0; k < truths[i].size(); k += 3)
      if (truths[i].values[k] > 0) {
        logerr.push_back(std::log(sim.prior.depth_m.values[k] / truths[i].values[k]));
        unc.push_back(sim.uncertainty.values[k]);
      }
    std::vector<double> sorted = logerr;
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(sorted.size() / 2), sorted.end());
    const double median = sorted[sorted.size() / 2];
    scales.push_back(median);
    for (double& e : logerr) e = std::abs(e - median);
    s.uncertainty_rank_corr += spearman(unc, logerr);
  }
  s.abs_rel /= static_cast<double>(inputs.size());
  s.uncertainty_rank_corr /= static_cast<double>(inputs.size());
  const double m = std::accumulate(scales.begin(), scales.end(), 0.0) / static_cast<double>(scales.size());
  for (double x : scales) s.log_scale_std += (x - m) * (x - m);
  s.log_scale_std = std::sqrt(s.log_scale_std / static_cast<double>(scales.size()));
  return s;
}

void check_levels(const std::vector<GridF>& inputs, const std::vector<GridF>& truths, const std::string& what) {
  const Stats d = measure(inputs, truths, PriorLevel::kDefault);
  const Stats p = measure(inputs, truths, PriorLevel::kPoor);
  std::printf("%s: AbsRel default %.4f poor %.4f (x%.2f), log-scale std %.4f, uncertainty rank corr %.3f\n", what.c_str(),
              d.abs_rel, p.abs_rel, p.abs_rel / d.abs_rel, d.log_scale_std, d.uncertainty_rank_corr);
  EXPECT_GE(d.abs_rel, 0.05) << what;
  EXPECT_LE(d.abs_rel, 0.07) << what;
  EXPECT_GE(d.log_scale_std, 0.03) << what;
  EXPECT_GE(p.abs_rel / d.abs_rel, 1.8) << what;
  EXPECT_LE(p.abs_rel / d.abs_rel, 2.2) << what;
  EXPECT_GT(d.uncertainty_rank_corr, 0.3) << what;
}

}  // namespace

TEST(SimulatedPrior, StatisticsOnDenseScenes) {
  std::vector<GridF> depths;
  for (std::uint64_t s = 0; s < 40; ++s) depths.push_back(street_depth(s));
  check_levels(depths, depths, "dense street scenes");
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
  check_levels(dense, sparse, "KITTI LiDAR");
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
