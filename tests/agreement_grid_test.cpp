// The prior agreement's image grid (i2p/engines/verification.hpp), shared by every variant of the agreement:
// which pixel a camera-frame point falls in, and which points of a pose are the visible surface.
#include <gtest/gtest.h>

#include <algorithm>
#include <random>

#include "i2p/engines/verification.hpp"

using namespace i2p;
using engines::AgreementGrid;

namespace {

geometry::PinholeCamera test_camera() {
  geometry::PinholeCamera c;
  c.fx = c.fy = 300;
  c.cx = 255.5;
  c.cy = 79.5;
  c.width = 512;
  c.height = 160;
  return c;
}

float margin_behind(float front_m) {
  return std::max(engines::kVisibleBehindM, engines::kVisibleBehindRel * front_m);
}

}  // namespace

TEST(AgreementGrid, APointFallsInThePixelWhoseCentreItProjectsNearestAndNowhereOutsideOrTooNear) {
  const auto camera = test_camera();
  const AgreementGrid grid(camera);
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> col(0, camera.width - 1), row(0, camera.height - 1);
  std::uniform_real_distribution<double> depth(0.6, 80), offset(-0.45, 0.45);
  for (int k = 0; k < 500; ++k) {
    const int c = col(rng), r = row(rng);
    const auto px = grid.pixel(camera.unproject({c + offset(rng), r + offset(rng)}, depth(rng)));
    ASSERT_TRUE(px) << k;
    EXPECT_EQ(px->col, c) << k;
    EXPECT_EQ(px->row, r) << k;
  }
  EXPECT_FALSE(grid.pixel(camera.unproject({100, 50}, 0.5)));  // not beyond kAgreementMinDepthM
  EXPECT_FALSE(grid.pixel(camera.unproject({100, 50}, -5)));   // behind the camera
  EXPECT_FALSE(grid.pixel(camera.unproject({camera.width - 0.4, 50}, 10)));
  EXPECT_FALSE(grid.pixel(camera.unproject({-0.6, 50}, 10)));
  EXPECT_FALSE(grid.pixel(camera.unproject({100, camera.height + 3.0}, 10)));
}

TEST(AgreementGrid, VisibleMeansWithinTheMarginBehindTheCellsNearestWhateverTheOrderOfAdding) {
  const auto camera = test_camera();
  AgreementGrid grid(camera);
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> depth(1, 80);
  const int cell = engines::kAgreementCellPx;
  for (int k = 0; k < 300; ++k) {
    grid.clear();
    const float front = depth(rng), margin = margin_behind(front);
    const AgreementGrid::Pixel a{(k * 7) % camera.width, (k * 3) % camera.height};
    // Another pixel of the same cell, and one of the next cell along the row.
    const AgreementGrid::Pixel same{a.col - a.col % cell + (a.col + 1) % cell, a.row};
    const AgreementGrid::Pixel next{(a.col / cell + 1) * cell % camera.width, a.row};
    grid.add(a, front + 3 * margin);  // a far point first: the nearest decides, not the first
    grid.add(a, front);
    EXPECT_TRUE(grid.visible(a, front)) << k;
    EXPECT_TRUE(grid.visible(same, front + 0.9f * margin)) << k;
    EXPECT_FALSE(grid.visible(same, front + 1.1f * margin)) << k;
    EXPECT_FALSE(grid.visible(a, front + 3 * margin)) << k;
    EXPECT_TRUE(grid.visible(next, front + 50)) << k;  // another cell: nothing in front of it there
  }
  grid.clear();  // forgets every point added
  EXPECT_TRUE(grid.visible({0, 0}, 1000));
}

TEST(AgreementGrid, DepthAgreesWithinTheToleranceOfThePriorsDepth) {
  for (double d : {1.0, 4.0, 5.0, 20.0, 60.0}) {
    const double tol = std::max(engines::kAgreeToleranceM, engines::kAgreeToleranceRel * d);
    EXPECT_TRUE(engines::depth_agrees(d + 0.99 * tol, d)) << d;
    EXPECT_TRUE(engines::depth_agrees(d - 0.99 * tol, d)) << d;
    EXPECT_FALSE(engines::depth_agrees(d + 1.01 * tol, d)) << d;
    EXPECT_FALSE(engines::depth_agrees(d - 1.01 * tol, d)) << d;
  }
  EXPECT_TRUE(engines::is_agreement_structure(-1.0f, 1.6));  // y down: 2.6 m above the ground
  EXPECT_FALSE(engines::is_agreement_structure(1.4f, 1.6));  // 0.2 m above: the ground band
}
