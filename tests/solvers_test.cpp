#include <gtest/gtest.h>

#include <random>

#include "i2p/solvers/point_index.hpp"
#include "i2p/solvers/similarity.hpp"

using namespace i2p;

TEST(Umeyama, RecoversAKnownSimilarity) {
  std::mt19937 rng(3);
  std::normal_distribution<double> N(0, 5);
  Eigen::Matrix3Xd src(3, 200), dst(3, 200);
  const geometry::Pose T = geometry::Pose::from_axis_angle({0.2, -1.1, 0.4}, {3, -1, 7});
  const double scale = 1.07;
  for (int i = 0; i < 200; ++i) {
    src.col(i) << N(rng), N(rng), N(rng);
    dst.col(i) = scale * T.rotation() * src.col(i) + T.translation_m();
  }
  const auto sim = solvers::umeyama(src, dst, Eigen::VectorXd::Ones(200), true);
  ASSERT_TRUE(sim.valid);
  EXPECT_NEAR(sim.scale, scale, 1e-9);
  EXPECT_TRUE(sim.rigid.is_approx(T, 1e-9));
  const auto rigid = solvers::umeyama(src, dst, Eigen::VectorXd::Ones(200), false);
  EXPECT_DOUBLE_EQ(rigid.scale, 1.0);
  // Weights: zero-weight outliers do not matter.
  dst.col(0) << 1e3, 1e3, 1e3;
  Eigen::VectorXd w = Eigen::VectorXd::Ones(200);
  w[0] = 0;
  EXPECT_TRUE(solvers::umeyama(src, dst, w, true).rigid.is_approx(T, 1e-9));
}

TEST(Umeyama, YawOnlyAndDegenerate) {
  Eigen::Matrix3Xd src = Eigen::Matrix3Xd::Random(3, 50) * 10, dst(3, 50);
  const geometry::Pose T = geometry::Pose::from_yaw_y(2.5, {1, 0.5, -2});
  for (int i = 0; i < 50; ++i) dst.col(i) = T * Eigen::Vector3d(src.col(i));
  const auto sim = solvers::umeyama(src, dst, Eigen::VectorXd::Ones(50), false, true);
  EXPECT_TRUE(sim.rigid.is_approx(T, 1e-9));
  EXPECT_FALSE(solvers::umeyama(src.leftCols(2), dst.leftCols(2), Eigen::VectorXd::Ones(2), true).valid);
  EXPECT_FALSE(solvers::umeyama(src, dst, Eigen::VectorXd::Zero(50), true).valid);
}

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
