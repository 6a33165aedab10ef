#include "i2p/engines/surface_lifting.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <opencv2/ximgproc/edge_filter.hpp>
#include <vector>

namespace i2p::engines {

namespace {

// LiftedSurface::pixel_noise_log on the grid's log depth, over the usable cells whose 4 neighbours are
// usable.
double pixel_noise(const cv::Mat& logd, const cv::Mat& usable) {
  std::vector<float> dev;
  dev.reserve(static_cast<size_t>(logd.total()));
  for (int i = 1; i + 1 < logd.rows; ++i)
    for (int j = 1; j + 1 < logd.cols; ++j) {
      if (!usable.at<uchar>(i, j) || !usable.at<uchar>(i - 1, j) || !usable.at<uchar>(i + 1, j) ||
          !usable.at<uchar>(i, j - 1) || !usable.at<uchar>(i, j + 1))
        continue;
      const float mean4 = 0.25f * (logd.at<float>(i - 1, j) + logd.at<float>(i + 1, j) +
                                   logd.at<float>(i, j - 1) + logd.at<float>(i, j + 1));
      dev.push_back(std::abs(logd.at<float>(i, j) - mean4));
    }
  if (dev.size() < 100) return 0.0;
  const auto mid = dev.begin() + static_cast<std::ptrdiff_t>(dev.size() / 2);
  std::nth_element(dev.begin(), mid, dev.end());
  return 1.4826 * static_cast<double>(*mid);
}

}  // namespace

LiftedSurface lift_surface(const data::RegistrationInput& in, const LiftSettings& s) {
  const data::DepthPrior& prior = *in.prior;
  const int stride = std::max(1, s.stride_px), r0 = stride / 2, c0 = stride / 2;
  // The lifted grid: cell (i, j) is pixel (c0 + j stride, r0 + i stride).
  const int rows = prior.height() > r0 ? (prior.height() - r0 + stride - 1) / stride : 0;
  const int cols = prior.width() > c0 ? (prior.width() - c0 + stride - 1) / stride : 0;
  // A depth the lifting takes (NaN fails both tests); d > 0 as well, should min_depth_m be set to 0 or below.
  auto in_range = [&](float d) { return d >= s.min_depth_m && d <= s.max_depth_m && d > 0; };
  cv::Mat depth(rows, cols, CV_32F), logd(rows, cols, CV_32F), conf(rows, cols, CV_32F),
      usable(rows, cols, CV_8U);
  for (int i = 0; i < rows; ++i)
    for (int j = 0; j < cols; ++j) {
      const float d = prior.depth_m.at(c0 + j * stride, r0 + i * stride);
      const float c = prior.confidence.at(c0 + j * stride, r0 + i * stride);
      depth.at<float>(i, j) = d;
      // A NaN or infinite depth (never lifted) reads as 1 km to the filters, whose range tables need finite
      // input.
      logd.at<float>(i, j) = std::log(std::isfinite(d) ? std::max(d, 1e-3f) : 1e3f);
      conf.at<float>(i, j) = std::isfinite(c) ? std::max(c, 0.0f) : 0.0f;
      usable.at<uchar>(i, j) = in_range(d) && c >= s.min_confidence ? 1 : 0;
    }
  LiftedSurface out;
  out.pixel_noise_log = pixel_noise(logd, usable);
  if (s.smooth_px > 0 && rows > 0 && cols > 0 && out.pixel_noise_log >= s.smooth_above_noise) {
    // Normalised convolution: 1 / d' = sum w c / d / sum w c over the joint bilateral weights w (range from
    // log D), c the confidence (0 outside [min_depth_m, max_depth_m] and for d <= 0), so unreliable pixels
    // (sky, the filled region above the LiDAR's reach) do not pull their neighbours.
    cv::Mat num(rows, cols, CV_32F), den(rows, cols, CV_32F), num_s, den_s;
    for (int i = 0; i < rows; ++i)
      for (int j = 0; j < cols; ++j) {
        const float d = depth.at<float>(i, j);
        const float c = in_range(d) ? conf.at<float>(i, j) : 0.0f;
        num.at<float>(i, j) = c > 0 ? c / d : 0.0f;
        den.at<float>(i, j) = c;
      }
    const double sigma_cells = s.smooth_px / stride;  // the spatial std on the grid
    const int diameter = 2 * static_cast<int>(std::ceil(2 * sigma_cells)) + 1;
    cv::ximgproc::jointBilateralFilter(logd, num, num_s, diameter, s.smooth_log, sigma_cells);
    cv::ximgproc::jointBilateralFilter(logd, den, den_s, diameter, s.smooth_log, sigma_cells);
    // Cells whose window reaches outside the grid keep their depth: a one-sided or mirrored average of a
    // tilted plane (the ground at the image's bottom) is biased. (The filters' border is OpenCV's default
    // reflection: with BORDER_CONSTANT 0, outside the joint image's range, OpenCV 4.6's jointBilateralFilter
    // crashed in about one run in three of the poor prior x 200, in the filter itself.)
    const int radius = diameter / 2;
    for (int i = radius; i < rows - radius; ++i)
      for (int j = radius; j < cols - radius; ++j) {
        const float n = num_s.at<float>(i, j), w = den_s.at<float>(i, j);
        if (w > 1e-4f && n > 0) depth.at<float>(i, j) = w / n;
      }
    out.smoothed = true;
  }
  // Which pixels are lifted and their weights are the pixel's own (its unsmoothed depth and confidence).
  std::vector<Eigen::Vector3f> pts;
  std::vector<float> w;
  for (int i = 0; i < rows; ++i)
    for (int j = 0; j < cols; ++j) {
      if (!usable.at<uchar>(i, j)) continue;
      const int r = r0 + i * stride, c = c0 + j * stride;
      pts.push_back(
          (in.camera.ray_unnormalised({c, r}) * depth.at<float>(i, j)).cast<float>());  // Eq. (5): p = z d~
      w.push_back(conf.at<float>(i, j));
    }
  out.points.resize(3, static_cast<Eigen::Index>(pts.size()));
  out.weights.resize(static_cast<Eigen::Index>(pts.size()));
  for (size_t i = 0; i < pts.size(); ++i) {
    out.points.col(static_cast<Eigen::Index>(i)) = pts[i];
    out.weights[static_cast<Eigen::Index>(i)] = w[i];
  }
  return out;
}

double ground_height_y(const Eigen::Matrix3Xf& pts) {
  constexpr double kBin = 0.05, kMax = 4.0;
  std::vector<int> hist(static_cast<size_t>(kMax / kBin), 0);
  for (Eigen::Index i = 0; i < pts.cols(); ++i) {
    const double y = pts(1, i);
    if (y > 0.5 && y < kMax) ++hist[static_cast<size_t>(y / kBin)];
  }
  const auto best = std::max_element(hist.begin(), hist.end());
  if (*best == 0) return 1.65;
  return (static_cast<double>(best - hist.begin()) + 0.5) * kBin;
}

}  // namespace i2p::engines
