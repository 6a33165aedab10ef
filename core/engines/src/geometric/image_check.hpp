// The geometric engine's image check (private to the engine; GeometricSettings::image_check_gain): the one
// place the image's pixels reach the engine. The LiDAR cloud's occluding contours, projected under a pose,
// should fall on edges of the image; slid metres along the optical axis, the near ones move off them. Where
// the image's edges fit the contours clearly better at such a slide than at the pose, the image doubts the
// position along the road that the prior accepted (the prior's depth errors are larger than such a slide
// changes; the image's edges are where they are).
#pragma once

#include <opencv2/core.hpp>
#include <optional>

#include "i2p/data/image.hpp"
#include "i2p/geometry/pose.hpp"
#include "projective_terms.hpp"

namespace i2p::engines::geometric {

// Distance from each pixel to the image's nearest vertical edge, relative to its local mean: the strongest
// kImageEdgeShare of |dI/du| of the grey image (after a 5 x 5 Gaussian of kImageBlurSigmaPx), the distance
// (px) truncated at truncate_px, divided by 1 + its mean over a kLocalMeanWindowPx square (texture makes
// edges dense; a short distance there says little). Empty for an empty image.
class ImageEdgeMap {
 public:
  static constexpr double kImageEdgeShare = 0.08;
  static constexpr double kImageBlurSigmaPx = 1.0;
  static constexpr int kLocalMeanWindowPx = 41;

  ImageEdgeMap(const data::ImageRgb8& image, float truncate_px);
  bool empty() const { return map_.empty(); }
  int width() const { return map_.cols; }
  int height() const { return map_.rows; }
  double at(double u, double v) const;  // bilinear; u in [0, width - 1), v in [0, height - 1)

 private:
  cv::Mat map_;  // CV_32F
};

// The check's measure: with the projective terms' edges selected at T (ProjectiveTerms::select), the
// relative gain (c(0) - min_d c(d)) / c(0) of the best slide d of -+kImageCheckSlidesM along the optical
// axis, c the mean of the map over the edges nearer than kImageCheckRangeM under T and inside the image under
// every slide. nullopt when the map does not have the camera's size or fewer than kImageCheckMinEdges edges
// count.
inline constexpr double kImageCheckSlidesM[] = {2.0, 2.5, 3.0};
inline constexpr const char* kDiagnosticImageAxisGain = "image_axis_gain";  // with record_flag_features
inline constexpr double kImageCheckRangeM = 25.0;
inline constexpr int kImageCheckMinEdges = 20;
std::optional<double> image_axis_gain(ProjectiveTerms& projective, const ImageEdgeMap& map,
                                      const Eigen::Matrix3Xf& cloud, const geometry::Pose& T);

}  // namespace i2p::engines::geometric
