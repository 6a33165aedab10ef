#include "image_check.hpp"

#include <algorithm>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "pose_moves.hpp"

namespace i2p::engines::geometric {

ImageEdgeMap::ImageEdgeMap(const data::ImageRgb8& image, float truncate_px) {
  const int w = image.width, h = image.height;
  if (image.empty() || w < 2 || h < 2) return;
  cv::Mat grey(h, w, CV_32F);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      const std::uint8_t* p = image.pixel(c, r);
      grey.at<float>(r, c) = 0.299f * p[0] + 0.587f * p[1] + 0.114f * p[2];  // ITU-R BT.601 luma
    }
  cv::GaussianBlur(grey, grey, cv::Size(5, 5), kImageBlurSigmaPx);
  cv::Mat gx;
  cv::Sobel(grey, gx, CV_32F, 1, 0, 3, 0.125);  // dI/du, grey levels per px
  gx = cv::abs(gx);
  // The threshold: the (1 - kImageEdgeShare) quantile of |dI/du|, at least 1 grey level per px (a flat image
  // has no edges rather than edges everywhere).
  std::vector<float> g(gx.begin<float>(), gx.end<float>());
  const auto k = static_cast<std::ptrdiff_t>((1.0 - kImageEdgeShare) * static_cast<double>(g.size()));
  std::nth_element(g.begin(), g.begin() + k, g.end());
  const float threshold = std::max(1.0f, g[static_cast<size_t>(k)]);
  cv::Mat dt;
  cv::distanceTransform(gx < threshold, dt, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  dt = cv::min(dt, truncate_px);
  cv::Mat local;
  cv::boxFilter(dt, local, CV_32F, cv::Size(kLocalMeanWindowPx, kLocalMeanWindowPx));
  map_ = dt / (local + 1.0f);
}

double ImageEdgeMap::at(double u, double v) const { return bilinear(map_, u, v); }

std::optional<double> image_axis_gain(ProjectiveTerms& projective, const ImageEdgeMap& map,
                                      const Eigen::Matrix3Xf& cloud, const geometry::Pose& T) {
  const geometry::PinholeCamera& cam = projective.camera();
  if (map.empty() || map.width() != cam.width || map.height() != cam.height) return std::nullopt;
  projective.select(cloud, T, /*with_depth=*/false);
  std::vector<geometry::Pose> poses = {T};
  for (double d : kImageCheckSlidesM)
    for (double sign : {-1.0, 1.0}) poses.push_back(slid_along_axis(T, sign * d));
  const ProjectiveTerms::EdgeMeans m =
      projective.mean_over_edges(poses, kImageCheckRangeM, [&](double u, double v) { return map.at(u, v); });
  if (m.edges < kImageCheckMinEdges || m.means[0] <= 0) return std::nullopt;
  const double best = *std::min_element(m.means.begin() + 1, m.means.end());
  return (m.means[0] - best) / m.means[0];
}

}  // namespace i2p::engines::geometric
