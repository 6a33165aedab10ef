// The geometric engine's projective (2D-3D) terms (private to the engine), both read from the LiDAR cloud
// projected under the current pose (one z-buffer per selection):
// - Edges: occluding edges of the LiDAR cloud should fall on the depth edges of the prior, whose image
//   positions are exact even where its depths are not (in the spirit of Levinson & Thrun, "Automatic online
//   calibration of cameras and lasers", RSS 2013). The residual of an edge point is the distance (px) from
//   its projection to the nearest prior edge, read from a distance transform; it constrains the pose through
//   the image's angles rather than the prior's metric depth.
// - Depth (GeometricSettings::depth_term_weight): each visible LiDAR point y projects to a pixel u, where the
//   prior predicts its log depth up to the scale field,
//     r = log D(u) - log k(u) - log z,   z = (T y)_z,   log k(u) = s_0 + sum_j b_j(u) s_j,
//   sigma = sqrt(prior_sigma_rel^2 + (prior_sigma0_m / z)^2) in log depth. Its correspondence is the ray (no
//   nearest-neighbour search) and it models the prior's error where it lives, along the ray in log depth (the
//   RMDE's view of a depth prior, paper Sec. III-B, used here as a measurement rather than a feature).
#pragma once

#include <Eigen/Core>
#include <array>
#include <functional>
#include <opencv2/core.hpp>
#include <optional>
#include <vector>

#include "i2p/data/protocol.hpp"
#include "i2p/engines/geometric_engine.hpp"
#include "scale_field.hpp"

namespace i2p::engines::geometric {

// Bilinear read of a CV_32F map at (u, v) px; u in [0, cols - 1), v in [0, rows - 1).
double bilinear(const cv::Mat& m, double u, double v);

class ProjectiveTerms {
 public:
  // Reads the prior's log depth, its edges and (with the depth term) its usable pixels. `s` must outlive
  // this.
  ProjectiveTerms(const data::RegistrationInput& in, const GeometricSettings& s);

  // Foreground points at occluding edges of the cloud seen from pose T (a z-buffer at the image's size) and,
  // with the depth term and with_depth, at most depth_term_points of the visible points on its usable pixels
  // (evenly in the image).
  void select(const Eigen::Matrix3Xf& cloud, const geometry::Pose& T, bool with_depth = true);

  // Adds the edge residuals' normal equations for the left perturbation [w, v] of T (the first 6 unknowns);
  // returns how many edges took part.
  int accumulate_edges(const geometry::Pose& T, Eigen::MatrixXd& H, Eigen::VectorXd& g) const;
  size_t size() const { return edges_.size(); }

  // Adds the depth residuals' normal equations: the pose (the first 6 unknowns) and, where the refinement
  // estimates the scale (scale_terms 1, or 1 + the field's nodes), s_0 and the nodes after it. Jacobians:
  // dr/dxi = (grad log D(u) du/dp - [0 0 1/z]) [-[p]x | I], dr/ds_0 = -1, dr/ds_j = -b_j(u).
  void accumulate_depth(const geometry::Pose& T, const Eigen::VectorXd& log_scale, int scale_terms,
                        Eigen::MatrixXd& H, Eigen::VectorXd& g) const;

  // Mean truncated distance (px) from the selected edges, projected under T, to the prior's edges: a chamfer
  // score that reads bearings only, so the prior's scale error does not move its minimum. Edges that leave
  // the image count as the truncation distance. It scores slides of metres (the slide search) at the midpoint
  // of the two returns' projections, not at the contour point the refinement uses (docs/geometric-engine.md).
  double chamfer(const geometry::Pose& T) const;

  // The mean of score(u, v) (px coordinates) at the selected edges' projections (the midpoint of the two
  // returns, as chamfer) under each of `poses`, over the edges whose foreground lies within max_range_m
  // (depth, m) under poses[0] and that project inside the image under every pose; `edges` counts them.
  struct EdgeMeans {
    std::vector<double> means;  // one per pose (0 when no edge counts)
    int edges = 0;
  };
  EdgeMeans mean_over_edges(const std::vector<geometry::Pose>& poses, double max_range_m,
                            const std::function<double(double, double)>& score) const;
  const geometry::PinholeCamera& camera() const { return cam_; }

 private:
  // The pixel of the midpoint of fg's and bg's projections under T; nullopt when either is within 1 m of
  // the camera plane or the pixel is outside [1, width - 2] x [1, height - 2].
  std::optional<Eigen::Vector2d> midpoint_pixel(const geometry::Pose& T, const Eigen::Vector3f& fg,
                                                const Eigen::Vector3f& bg) const;
  geometry::PinholeCamera cam_;
  Eigen::Vector3d scanner_cam_;  // the scanner's origin in the camera frame (m)
  ScaleGrid grid_;               // the scale field's layout (the depth term's taps)
  const GeometricSettings& s_;
  cv::Mat logd_, gx_, gy_;  // the prior's log depth and its gradient (per px; gy_ only with the depth term)
  cv::Mat dt_, dtx_, dty_;  // distance (px) to the prior's nearest edge, and its gradient
  cv::Mat depth_ok_;        // the depth term's usable pixels (CV_8U, nonzero: usable)
  std::vector<Eigen::Vector3f> depth_points_;  // the depth term's LiDAR points (cloud frame)
  struct Contour {
    Eigen::Vector3f point;   // where the contour lies (cloud frame): the refinement's residual
    Eigen::Vector3f fg, bg;  // the two returns it lies between (cloud frame)
  };
  std::vector<Contour> edges_;
  std::vector<float> zbuf_;               // select's z-buffer (m), one per pixel, valid where owner_ >= 0
  std::vector<int> owner_;                // the cloud point seen at each pixel (-1: none)
  std::array<int, 4> box_{0, -1, 0, -1};  // rows r0..r1, columns c0..c1 that select wrote last (empty)
};

}  // namespace i2p::engines::geometric
