// Lifting the depth prior to surface points: the pixel-noise estimate and the edge-preserving smoothing that
// runs above a noise level (LiftSettings::smooth_px / smooth_log / smooth_above_noise).
#include "i2p/engines/surface_lifting.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>

#include "i2p/data/random.hpp"

using namespace i2p;

namespace {

constexpr int kWidth = 512, kHeight = 160;

// A 512 x 160 input (KITTI-like intrinsics) whose prior is depth(c, r) * exp(sigma_log * N(0, 1)) per pixel,
// fully confident.
data::RegistrationInput input_with(const std::function<double(int, int)>& depth, double sigma_log,
                                   std::uint64_t seed) {
  data::RegistrationInput in;
  in.camera.fx = in.camera.fy = 360;
  in.camera.cx = kWidth / 2.0;
  in.camera.cy = kHeight / 2.0;
  in.camera.width = kWidth;
  in.camera.height = kHeight;
  data::DepthPrior prior;
  prior.depth_m = data::GridF(kWidth, kHeight);
  prior.confidence = data::GridF(kWidth, kHeight, 1.0f);
  data::Rng rng(seed);
  for (int r = 0; r < kHeight; ++r)
    for (int c = 0; c < kWidth; ++c)
      prior.depth_m.at(c, r) = static_cast<float>(depth(c, r) * std::exp(sigma_log * rng.normal()));
  in.prior = std::move(prior);
  return in;
}

engines::LiftSettings smoothing_always() {
  engines::LiftSettings s;
  s.smooth_px = 2.5;
  s.smooth_above_noise = 0;
  return s;
}

// Depth of each lifted point (its z), in lifting order.
std::vector<double> depths(const engines::LiftedSurface& l) {
  std::vector<double> z(static_cast<size_t>(l.points.cols()));
  for (Eigen::Index i = 0; i < l.points.cols(); ++i) z[static_cast<size_t>(i)] = l.points(2, i);
  return z;
}

}  // namespace

TEST(SurfaceLifting, PixelNoiseMeasuresTheLogNoise) {
  const auto flat = [](int, int) { return 20.0; };
  // White noise: a cell minus the mean of its 4 neighbours has std sigma sqrt(1 + 4 / 16).
  for (double sigma : {0.01, 0.03}) {
    const auto l = engines::lift_surface(input_with(flat, sigma, 1), {});
    EXPECT_NEAR(l.pixel_noise_log, sigma * std::sqrt(1.25), 0.1 * sigma) << "sigma " << sigma;
    EXPECT_FALSE(l.smoothed);  // smooth_px 0 by default
  }
  EXPECT_LT(engines::lift_surface(input_with(flat, 0.0, 1), {}).pixel_noise_log, 1e-6);
}

TEST(SurfaceLifting, SmoothsOnlyAboveTheNoiseLevel) {
  const auto flat = [](int, int) { return 20.0; };
  engines::LiftSettings s;
  s.smooth_px = 2.5;
  s.smooth_above_noise = 0.021;
  EXPECT_FALSE(engines::lift_surface(input_with(flat, 0.01, 2), s).smoothed);
  EXPECT_TRUE(engines::lift_surface(input_with(flat, 0.03, 2), s).smoothed);
}

TEST(SurfaceLifting, SmoothingTakesOutNoiseAndKeepsPlanesAndEdges) {
  // Left half a wall at 10 m, right half one at 30 m (a depth edge at column 256), log noise 0.04.
  const auto step = [](int c, int) { return c < kWidth / 2 ? 10.0 : 30.0; };
  const auto noisy = input_with(step, 0.04, 3);
  const auto raw = engines::lift_surface(noisy, {}),
             smooth = engines::lift_surface(noisy, smoothing_always());
  ASSERT_TRUE(smooth.smoothed);
  ASSERT_EQ(raw.points.cols(), smooth.points.cols());  // the same pixels are lifted
  double err_raw = 0, err_smooth = 0, worst_near_edge = 0;
  const auto zr = depths(raw), zs = depths(smooth);
  for (Eigen::Index i = 0; i < smooth.points.cols(); ++i) {
    // Column of the point (its pixel's u) and its true depth.
    const double u = 360 * smooth.points(0, i) / smooth.points(2, i) + kWidth / 2.0;
    const double truth = u < kWidth / 2 ? 10.0 : 30.0;
    err_raw += std::pow(std::log(zr[static_cast<size_t>(i)] / truth), 2);
    err_smooth += std::pow(std::log(zs[static_cast<size_t>(i)] / truth), 2);
    if (std::abs(u - kWidth / 2.0) < 6)
      worst_near_edge = std::max(worst_near_edge, std::abs(std::log(zs[static_cast<size_t>(i)] / truth)));
  }
  const double n = static_cast<double>(smooth.points.cols());
  std::printf("log depth error rms: raw %.4f, smoothed %.4f; worst within 6 px of the edge %.4f\n",
              std::sqrt(err_raw / n), std::sqrt(err_smooth / n), worst_near_edge);
  EXPECT_LT(std::sqrt(err_smooth / n), 0.5 * std::sqrt(err_raw / n));
  EXPECT_LT(worst_near_edge, 0.2) << "the smoothing mixed the two walls across their edge (log 30/10 = 1.1)";

  // A noise-free plane seen at an angle (the ground: depth 1.65 fy / (v - cy) below the horizon, capped at 45
  // m): inverse depth is affine in the pixel, so the smoothing leaves it in place.
  const auto ground = [](int, int r) {
    return r > kHeight / 2 + 12 ? 1.65 * 360 / (r - kHeight / 2.0) : 45.0;
  };
  const auto g = input_with(ground, 0.0, 4);
  const auto zg = depths(engines::lift_surface(g, {})),
             zgs = depths(engines::lift_surface(g, smoothing_always()));
  double worst = 0;
  for (size_t i = 0; i < zg.size(); ++i)
    if (zg[i] < 30) worst = std::max(worst, std::abs(zgs[i] / zg[i] - 1));
  std::printf("ground plane: worst relative change by the smoothing %.5f\n", worst);
  EXPECT_LT(worst, 0.01);
}

TEST(SurfaceLifting, NonFiniteAndNegativePriorValuesAreSkippedNotSpread) {
  // A noisy wall with holes of NaN, +inf, negative and zero depth and a NaN confidence, smoothing forced on.
  auto in = input_with([](int, int) { return 15.0; }, 0.04, 5);
  const float bad[] = {std::nanf(""), std::numeric_limits<float>::infinity(), -3.0f, 0.0f};
  data::DepthPrior holed = *in.prior;
  for (int r = 0; r < kHeight; r += 7)
    for (int c = 0; c < kWidth; c += 5) holed.depth_m.at(c, r) = bad[(r + c) % 4];
  holed.confidence.at(101, 51) = std::nanf("");
  in.prior = std::move(holed);
  const auto l = engines::lift_surface(in, smoothing_always());
  ASSERT_TRUE(l.smoothed);
  ASSERT_GT(l.points.cols(), 1000);
  EXPECT_TRUE(l.points.allFinite());
  EXPECT_TRUE(l.weights.allFinite());
  for (Eigen::Index i = 0; i < l.points.cols(); ++i) {
    ASSERT_GT(l.points(2, i), 10.0f) << "point " << i;
    ASSERT_LT(l.points(2, i), 22.0f) << "point " << i;
  }
}
