#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "i2p/solvers/bev_search.hpp"
#include "i2p/solvers/point_index.hpp"

using namespace i2p;

TEST(PointIndex, NearestMatchesBruteForce) {
  const Eigen::Matrix3Xf pts = Eigen::Matrix3Xf::Random(3, 2000) * 20;
  const solvers::PointIndex index(pts);
  for (int q = 0; q < 100; ++q) {
    const Eigen::Vector3f x = Eigen::Vector3f::Random() * 20;
    const auto [j, d2] = index.nearest(x);
    Eigen::Index best;
    const float brute = (pts.colwise() - x).colwise().squaredNorm().minCoeff(&best);
    EXPECT_EQ(j, best);
    EXPECT_FLOAT_EQ(d2, brute);
    const auto k = index.nearest_k(x, 5);
    ASSERT_EQ(k.size(), 5u);
    EXPECT_EQ(k[0], best);
  }
  const Eigen::Matrix3Xf none(3, 0);
  EXPECT_EQ(solvers::PointIndex(none).nearest({0, 0, 0}).first, -1);
}

// The gated search: the nearest point when it lies within the radius, none otherwise.
TEST(PointIndex, BoundedNearestIsTheNearestWithinTheRadius) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> box(-20.0f, 20.0f), jitter(-0.5f, 0.5f);
  Eigen::Matrix3Xf pts(3, 2000);
  for (Eigen::Index i = 0; i < pts.cols(); ++i) pts.col(i) = Eigen::Vector3f(box(rng), box(rng), box(rng));
  const solvers::PointIndex index(pts);
  int inside = 0, outside = 0;
  for (int q = 0; q < 400; ++q) {
    // Every other query next to a point (within 0.87 m), the rest anywhere in the box (mostly > 1 m away).
    const Eigen::Vector3f x =
        q % 2 == 0 ? Eigen::Vector3f(pts.col(q) + Eigen::Vector3f(jitter(rng), jitter(rng), jitter(rng)))
                   : Eigen::Vector3f(box(rng), box(rng), box(rng));
    const auto [j, d2] = index.nearest(x);
    const float max_d2 = 1.0f;
    const auto [jb, d2b] = index.nearest(x, max_d2);
    if (d2 < max_d2) {
      ++inside;
      EXPECT_EQ(jb, j);
      EXPECT_FLOAT_EQ(d2b, d2);
    } else {
      ++outside;
      EXPECT_EQ(jb, -1);
      EXPECT_FLOAT_EQ(d2b, max_d2);
    }
  }
  EXPECT_GE(inside, 200);  // both branches are exercised
  EXPECT_GT(outside, 100);
  const Eigen::Matrix3Xf none(3, 0);
  EXPECT_EQ(solvers::PointIndex(none).nearest({0, 0, 0}, 4.0f).first, -1);
}

// The seeded search answers as the unseeded one does whatever the seed (the nearest point, a near one, a far
// one outside the gate, none, out of range); any_within agrees with brute force, with and without a seed.
TEST(PointIndex, SeededSearchAndAnyWithinAnswerAsTheExactSearch) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> box(-20.0f, 20.0f), jitter(-0.6f, 0.6f);
  std::uniform_int_distribution<int> pick(0, 1999);
  Eigen::Matrix3Xf pts(3, 2000);
  for (Eigen::Index i = 0; i < pts.cols(); ++i) pts.col(i) = Eigen::Vector3f(box(rng), box(rng), box(rng));
  const solvers::PointIndex index(pts);
  const float max_d2 = 1.0f;
  int within = 0, seeded_inside = 0;
  for (int q = 0; q < 600; ++q) {
    const Eigen::Vector3f x =
        q % 2 == 0 ? Eigen::Vector3f(pts.col(q) + Eigen::Vector3f(jitter(rng), jitter(rng), jitter(rng)))
                   : Eigen::Vector3f(box(rng), box(rng), box(rng));
    const auto exact = index.nearest(x, max_d2);
    const auto [nn, nn_d2] = index.nearest(x);
    // A near point that is not the nearest: the nearest of the query moved by 0.4 m.
    const int near = index.nearest(Eigen::Vector3f(x + Eigen::Vector3f(0.4f, 0, 0))).first;
    for (int seed : {nn, near, pick(rng), -1, 5000}) {
      const auto got = index.nearest(x, max_d2, seed);
      EXPECT_EQ(got.first, exact.first) << "query " << q << " seed " << seed;
      EXPECT_FLOAT_EQ(got.second, exact.second);
      if (seed >= 0 && seed < pts.cols() && (pts.col(seed) - x).squaredNorm() < max_d2) ++seeded_inside;
    }
    const bool brute = (pts.colwise() - x).colwise().squaredNorm().minCoeff() < max_d2;
    within += brute;
    EXPECT_EQ(index.any_within(x, max_d2), brute) << "query " << q;
    EXPECT_EQ(index.any_within(x, max_d2, near), brute) << "query " << q;
    EXPECT_EQ(index.any_within(x, max_d2, pick(rng)), brute) << "query " << q;
  }
  EXPECT_GT(within, 250);  // both answers are exercised
  EXPECT_LT(within, 550);
  EXPECT_GT(seeded_inside, 400);  // the seed's bound is used, not only the fallback
  const Eigen::Matrix3Xf none(3, 0);
  EXPECT_FALSE(solvers::PointIndex(none).any_within({0, 0, 0}, 4.0f, 0));
  EXPECT_EQ(solvers::PointIndex(none).nearest({0, 0, 0}, 4.0f, 0).first, -1);
}

namespace {

// 25 posts and short wall segments scattered over -+35 m (points 0.3 m apart along each wall).
std::vector<Eigen::Vector2f> posts_and_walls(std::mt19937& rng) {
  std::uniform_real_distribution<float> pos(-35.0f, 35.0f), unit(0.0f, 1.0f);
  std::vector<Eigen::Vector2f> out;
  for (int k = 0; k < 25; ++k) {
    const Eigen::Vector2f c(pos(rng), pos(rng));
    const float angle = unit(rng) * 6.283f, length = unit(rng) < 0.5f ? 0.0f : 2.0f + 6.0f * unit(rng);
    for (float t = 0; t <= length; t += 0.3f)
      out.emplace_back(c + t * Eigen::Vector2f(std::cos(angle), std::sin(angle)));
  }
  return out;
}

}  // namespace

// The bird's-eye-view search finds a constructed heading and offset: a template of scattered structure
// (posts, wall segments), the reference the same structure turned and shifted, plus clutter and dropped
// points, over many seeds. The strongest peak lies within a heading bin and two cells of the truth.
TEST(BevSearch, FindsTheHeadingAndOffsetOfAConstructedScene) {
  const solvers::BevSearchSettings s{128, 1.0, 4.0, 15.0, 1.0, 2.5};
  int found = 0;
  const int seeds = 40;
  for (int seed = 1; seed <= seeds; ++seed) {
    std::mt19937 rng(static_cast<unsigned>(seed));
    std::uniform_real_distribution<float> pos(-35.0f, 35.0f), unit(0.0f, 1.0f);
    const std::vector<Eigen::Vector2f> tmpl = posts_and_walls(rng);
    // The truth: a bin centre for the heading (bins of 4 degrees from -180), an offset within the radius.
    const int bin = static_cast<int>(rng() % 90);
    const double yaw = -M_PI + (bin + 0.5) * 2 * M_PI / 90;
    const Eigen::Vector2d u(pos(rng) / 3.5, pos(rng) / 3.5);
    const float c = static_cast<float>(std::cos(yaw)), sn = static_cast<float>(std::sin(yaw));
    std::vector<Eigen::Vector2f> ref;
    for (const auto& p : tmpl) {
      if (unit(rng) < 0.2f) continue;  // dropped: seen by one sensor only
      ref.emplace_back(c * p.x() - sn * p.y() + static_cast<float>(u.x()),
                       sn * p.x() + c * p.y() + static_cast<float>(u.y()));
    }
    for (int k = 0; k < 150; ++k) ref.emplace_back(pos(rng), pos(rng));  // clutter
    const auto peaks = solvers::bev_search(ref, std::vector<float>(ref.size(), 1.0f), tmpl,
                                           std::vector<float>(tmpl.size(), 1.0f), s, 6);
    ASSERT_FALSE(peaks.empty());
    ASSERT_LE(peaks.size(), 6u);
    for (size_t i = 1; i < peaks.size(); ++i) EXPECT_LE(peaks[i].score, peaks[i - 1].score);
    const double dyaw = std::abs(std::remainder(peaks[0].yaw - yaw, 2 * M_PI));
    if (dyaw < 4.0 * M_PI / 180 && (peaks[0].u - u).norm() <= 2.0) ++found;
  }
  // Clutter and dropped points may hide an occasional scene; nearly all are found.
  EXPECT_GE(found, seeds - 2) << found << " of " << seeds;
}

// The search at several scales: a template drawn too large by k (a prior whose metric scale is off) is found
// from the scale 1 / k, with the true heading and offset; at scales {1} the pooled search is the plain one.
TEST(BevSearch, ScaledSearchFindsATemplateDrawnAtAnotherScale) {
  const solvers::BevSearchSettings s{128, 1.0, 4.0, 15.0, 1.0, 2.5};
  int found = 0, found_plain = 0;
  const int seeds = 20;
  for (int seed = 1; seed <= seeds; ++seed) {
    std::mt19937 rng(static_cast<unsigned>(100 + seed));
    std::uniform_real_distribution<float> pos(-35.0f, 35.0f), unit(0.0f, 1.0f);
    const std::vector<Eigen::Vector2f> ref = posts_and_walls(rng);
    const int bin = static_cast<int>(rng() % 90);
    const double yaw = -M_PI + (bin + 0.5) * 2 * M_PI / 90;
    const Eigen::Vector2d u(pos(rng) / 3.5, pos(rng) / 3.5);
    const float k = 1.15f;  // the template is the scene drawn 15 % too large about its own origin
    const float c = static_cast<float>(std::cos(yaw)), sn = static_cast<float>(std::sin(yaw));
    std::vector<Eigen::Vector2f> tmpl;
    for (const auto& p : ref) {  // ref = R tmpl / k + u, so tmpl = k R^T (ref - u)
      const Eigen::Vector2f d = p - u.cast<float>();
      tmpl.emplace_back(k * (c * d.x() + sn * d.y()), k * (-sn * d.x() + c * d.y()));
    }
    const std::vector<float> wr(ref.size(), 1.0f), wt(tmpl.size(), 1.0f);
    const auto pooled = solvers::bev_search_scaled(ref, wr, tmpl, wt, s, {1.0, 1.0 / k}, 6);
    ASSERT_FALSE(pooled.empty());
    ASSERT_LE(pooled.size(), 6u);
    for (size_t i = 1; i < pooled.size(); ++i) EXPECT_LE(pooled[i].score, pooled[i - 1].score);
    const double dyaw = std::abs(std::remainder(pooled[0].yaw - yaw, 2 * M_PI));
    if (dyaw < 4.0 * M_PI / 180 && (pooled[0].u - u).norm() <= 2.0) ++found;
    const auto plain = solvers::bev_search(ref, wr, tmpl, wt, s, 6);
    found_plain += std::abs(std::remainder(plain[0].yaw - yaw, 2 * M_PI)) < 4.0 * M_PI / 180 &&
                   (plain[0].u - u).norm() <= 2.0;
    const auto one = solvers::bev_search_scaled(ref, wr, tmpl, wt, s, {1.0}, 6);
    ASSERT_EQ(one.size(), plain.size());
    for (size_t i = 0; i < one.size(); ++i) {
      EXPECT_EQ(one[i].yaw, plain[i].yaw);
      EXPECT_EQ(one[i].u, plain[i].u);
    }
  }
  std::printf("found at scales {1, 1/k}: %d of %d; at 1 alone: %d\n", found, seeds, found_plain);
  EXPECT_GE(found, seeds - 1) << found << " of " << seeds;
  EXPECT_LT(found_plain, seeds / 2) << "the plain search no longer needs the scales here";
}
