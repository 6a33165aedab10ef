#include <gtest/gtest.h>

#include <random>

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
    const Eigen::Vector3f x = q % 2 == 0 ? Eigen::Vector3f(pts.col(q) + Eigen::Vector3f(jitter(rng), jitter(rng), jitter(rng)))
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
