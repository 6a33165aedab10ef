#include "i2p/data/depth_prior.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>

using namespace i2p::data;

namespace {
GridF ramp(int w, int h, float start, float step) {
  GridF g(w, h);
  for (size_t i = 0; i < g.size(); ++i) g.values[i] = start + step * static_cast<float>(i);
  return g;
}
}  // namespace

TEST(Norm, InvertsUncertaintyBetweenPercentiles) {
  const GridF depth(100, 1, 10.0f);
  GridF unc(100, 1);
  for (int i = 0; i < 100; ++i)
    unc.values[i] = std::exp(-4.0f + 0.08f * static_cast<float>(i));  // log-uncertainty is a ramp
  const GridF c = normalize_uncertainty(unc, depth);
  for (int i = 1; i < 100; ++i) EXPECT_LE(c.values[i], c.values[i - 1]);  // more uncertain -> less confident
  EXPECT_FLOAT_EQ(c.values[0], 1.0f);   // below the 5th percentile: clipped to 1
  EXPECT_FLOAT_EQ(c.values[99], 0.0f);  // above the 95th percentile: clipped to 0
  EXPECT_NEAR(c.values[50], 0.5f, 0.02f);
  for (float v : c.values) EXPECT_TRUE(v >= 0 && v <= 1);
}

TEST(Norm, InvalidDepthGetsZeroAndConstantMapGetsOne) {
  GridF depth(4, 1, 5.0f);
  depth.values[2] = 0;
  const GridF c = normalize_uncertainty(GridF(4, 1, 3.0f), depth);
  EXPECT_EQ(c.values, (std::vector<float>{1, 1, 0, 1}));
}

TEST(DepthPrior, KindsAreExplicitAndChecked) {
  auto u = make_depth_prior(ramp(3, 2, 10.f, 0.5f), ramp(3, 2, 0.01f, 0.5f),
                            ConfidenceKind::kUniDepthUncertainty, "prior");
  ASSERT_TRUE(u.ok());
  EXPECT_GT(u->confidence.values[0], u->confidence.values[5]);
  auto c = make_depth_prior(ramp(3, 2, 10.f, 0.5f), ramp(3, 2, 0.1f, 0.1f),
                            ConfidenceKind::kNormalizedConfidence, "prior");
  ASSERT_TRUE(c.ok());
  EXPECT_FLOAT_EQ(c->confidence.values[5], 0.6f);  // passed through unchanged
  // A normalised confidence outside [0, 1] is rejected (never silently rescaled).
  auto bad =
      make_depth_prior(GridF(3, 2, 10.f), GridF(3, 2, 7.f), ConfidenceKind::kNormalizedConfidence, "prior");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("prior.confidence"), std::string::npos);
  EXPECT_NE(bad.error().message.find("[0, 1]"), std::string::npos);
  EXPECT_TRUE(parse_confidence_kind("uncertainty").ok());
  EXPECT_FALSE(parse_confidence_kind("auto").ok());
}

TEST(DepthPrior, RejectsBadDepthAndSizeMismatch) {
  GridF d(3, 2, 10.f);
  d.values[4] = NAN;
  auto nan = make_depth_prior(d, GridF(3, 2, 1.f), ConfidenceKind::kUniDepthUncertainty, "prior");
  ASSERT_FALSE(nan.ok());
  EXPECT_EQ(nan.error().code, i2p::ErrorCode::kInvalidArgument);
  EXPECT_NE(nan.error().message.find("prior.depth: pixel (1, 1) is not finite"), std::string::npos)
      << nan.error().message;
  d.values[4] = -1;
  auto neg = make_depth_prior(d, GridF(3, 2, 1.f), ConfidenceKind::kUniDepthUncertainty, "prior");
  ASSERT_FALSE(neg.ok());
  EXPECT_NE(neg.error().message.find("negative"), std::string::npos);
  auto size =
      make_depth_prior(GridF(3, 2, 1.f), GridF(2, 3, 1.f), ConfidenceKind::kUniDepthUncertainty, "prior");
  ASSERT_FALSE(size.ok());
  EXPECT_NE(size.error().message.find("2x3 differs from the depth map's 3x2"), std::string::npos);
  auto zero_unc =
      make_depth_prior(GridF(3, 2, 1.f), GridF(3, 2, 0.f), ConfidenceKind::kUniDepthUncertainty, "prior");
  ASSERT_FALSE(zero_unc.ok());
  EXPECT_NE(zero_unc.error().message.find("uncertainty must be positive"), std::string::npos);
}

// A map with (almost) nothing usable, or one depth everywhere, says nothing about the scene: refused with the
// reason instead of being answered with a meaningless pose.
TEST(DepthPrior, RejectsMapsThatCarryNoStructure) {
  const GridF conf(40, 10, 0.5f);
  auto far = make_depth_prior(GridF(40, 10, 1e30f), conf, ConfidenceKind::kNormalizedConfidence, "prior");
  ASSERT_FALSE(far.ok());
  EXPECT_NE(far.error().message.find("prior.depth: 0 of 400 pixels hold a usable depth in (0, 1000] m"),
            std::string::npos)
      << far.error().message;
  auto flat = make_depth_prior(GridF(40, 10, 12.f), conf, ConfidenceKind::kNormalizedConfidence, "prior");
  ASSERT_FALSE(flat.ok());
  EXPECT_NE(flat.error().message.find("every usable pixel holds the same depth"), std::string::npos);
  // The bound is a share: 5 % usable pixels (20 of 400) with some structure pass, 19 do not.
  for (int usable : {19, 20}) {
    GridF d(40, 10, 0.f);
    for (int i = 0; i < usable; ++i) d.values[static_cast<size_t>(i)] = 5.f + 0.1f * static_cast<float>(i);
    const auto p = make_depth_prior(d, conf, ConfidenceKind::kNormalizedConfidence, "prior");
    EXPECT_EQ(p.ok(), usable == 20) << usable;
  }
}

TEST(DepthPrior, NpyFilesLikeUniDepthWrites) {
  const auto dir = std::filesystem::temp_directory_path() / "i2p_prior_npy_test";
  std::filesystem::create_directories(dir);
  ASSERT_TRUE(write_npy(dir / "d.npy", {1, 1, 2, 3}, {1, 2, 3, 4, 5, 6}).ok());
  ASSERT_TRUE(write_npy(dir / "c.npy", {1, 1, 2, 3}, {0.1f, 0.2f, 0.3f, 0.4f, 0.5f, 10}).ok());
  ASSERT_TRUE(write_npy(dir / "c_small.npy", {1, 2, 2}, {1, 1, 1, 1}).ok());
  auto p = load_depth_prior_npy(dir / "d.npy", dir / "c.npy", ConfidenceKind::kUniDepthUncertainty);
  ASSERT_TRUE(p.ok()) << p.error().message;
  EXPECT_EQ(p->width(), 3);
  EXPECT_FLOAT_EQ(p->depth_m.at(2, 1), 6.0f);
  EXPECT_GT(p->confidence.at(0, 0), p->confidence.at(2, 1));
  auto mismatch =
      load_depth_prior_npy(dir / "d.npy", dir / "c_small.npy", ConfidenceKind::kUniDepthUncertainty);
  ASSERT_FALSE(mismatch.ok());
  EXPECT_NE(mismatch.error().message.find("differs"), std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST(DepthPrior, KittiPngDepth) {
  const auto path = std::filesystem::temp_directory_path() / "i2p_depth_png_test.png";
  cv::Mat m(2, 3, CV_16UC1, cv::Scalar(0));
  m.at<std::uint16_t>(0, 1) = 256 * 10;        // 10 m
  m.at<std::uint16_t>(1, 2) = 256 * 80 + 128;  // 80.5 m
  ASSERT_TRUE(cv::imwrite(path.string(), m));
  auto g = read_kitti_depth_png(path);
  ASSERT_TRUE(g.ok()) << g.error().message;
  EXPECT_FLOAT_EQ(g->at(1, 0), 10.0f);
  EXPECT_FLOAT_EQ(g->at(2, 1), 80.5f);
  EXPECT_FLOAT_EQ(g->at(0, 0), 0.0f);
  cv::Mat eight(2, 3, CV_8UC1, cv::Scalar(3));
  ASSERT_TRUE(cv::imwrite(path.string(), eight));
  auto bad = read_kitti_depth_png(path);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("16-bit"), std::string::npos);
  std::filesystem::remove(path);
}

// Depth is resampled by nearest neighbour: no value that is not in the input may appear (no depth is
// invented across an edge), and the sampling is pixel-centre aligned like the image's.
TEST(DepthPrior, ResizeInventsNoDepthAndIsCentreAligned) {
  GridF d(8, 4);
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 8; ++c) d.at(c, r) = c < 4 ? 5.0f : 50.0f;  // an edge between columns 3 and 4
  const GridF h = resize_nearest(d, 4, 2);
  for (float v : h.values) EXPECT_TRUE(v == 5.0f || v == 50.0f);
  EXPECT_FLOAT_EQ(h.at(1, 0), 5.0f);
  EXPECT_FLOAT_EQ(h.at(2, 0), 50.0f);
  // Centre alignment: output pixel c has its centre at input coordinate (c + 0.5) * s - 0.5 and takes one of
  // the (at most two) input pixels nearest to it; the first and last output pixels never shift outwards.
  GridF idx(9, 1);
  for (int c = 0; c < 9; ++c) idx.at(c, 0) = static_cast<float>(c);
  const GridF third = resize_nearest(idx, 3, 1);
  EXPECT_EQ(third.values, (std::vector<float>{1, 4, 7}));  // exact centres of 3-pixel cells
  const GridF half = resize_nearest(GridF(idx), 4, 1);
  for (int c = 0; c < 4; ++c)
    EXPECT_LE(std::abs(half.values[c] - ((static_cast<float>(c) + 0.5f) * 9.0f / 4.0f - 0.5f)), 0.5f + 1e-6f);
  const GridF cropped = crop_grid(d, 2, 1, 4, 2);
  EXPECT_EQ(cropped.values, (std::vector<float>{5, 5, 50, 50, 5, 5, 50, 50}));
}
