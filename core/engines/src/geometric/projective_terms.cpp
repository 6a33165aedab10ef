#include "projective_terms.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

namespace i2p::engines::geometric {

ProjectiveTerms::ProjectiveTerms(const data::RegistrationInput& in, const GeometricSettings& s)
    : cam_(in.camera),
      scanner_cam_(s.edge_scanner_origin && in.scanner_origin_cam_m ? *in.scanner_origin_cam_m
                                                                    : Eigen::Vector3d::Zero()),
      grid_(s.scale_grid_cols, s.scale_grid_rows, in.camera.width, in.camera.height),
      s_(s) {
  const int w = in.prior.width(), h = in.prior.height();
  logd_.create(h, w, CV_32F);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) logd_.at<float>(r, c) = std::log(std::max(in.prior->depth_m.at(c, r), 0.1f));
  // Left and right contours of objects only (horizontal jumps of log depth): the ground's depth changes fast
  // along image columns near the horizon without being an occluding edge.
  cv::Sobel(logd_, gx_, CV_32F, 1, 0, 3, 0.125);
  cv::Mat not_edge = cv::abs(gx_) < static_cast<float>(s.edge_log_gradient);
  cv::Mat dt;
  cv::distanceTransform(not_edge, dt, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  dt_ = cv::min(dt, s.edge_truncate_px);
  cv::Sobel(dt_, dtx_, CV_32F, 1, 0, 3, 0.125);
  cv::Sobel(dt_, dty_, CV_32F, 0, 1, 3, 0.125);
  if (s.depth_term_weight > 0) {
    // The depth term's pixels: usable prior depth, away from its depth edges (|grad log D| <=
    // depth_term_max_gradient per px at the pixel and its 8 neighbours, which bilinear reads touch).
    cv::Sobel(logd_, gy_, CV_32F, 0, 1, 3, 0.125);
    cv::Mat usable(h, w, CV_8U);
    for (int r = 0; r < h; ++r)
      for (int c = 0; c < w; ++c) {
        const float d = in.prior->depth_m.at(c, r);
        usable.at<uchar>(r, c) =
            d >= s.min_depth_m && d <= s.max_depth_m && in.prior->confidence.at(c, r) >= s.min_confidence
                ? 255
                : 0;
      }
    const float gmax = static_cast<float>(s.depth_term_max_gradient);
    const cv::Mat smooth = (cv::abs(gx_) <= gmax) & (cv::abs(gy_) <= gmax) & usable;
    cv::erode(smooth, depth_ok_, cv::Mat::ones(3, 3, CV_8U));
  }
}

void ProjectiveTerms::select(const Eigen::Matrix3Xf& cloud, const geometry::Pose& T, bool with_depth) {
  const int w = cam_.width, h = cam_.height;
  // The z-buffer is kept between calls: only the previous call's box of written pixels is cleared (a pixel's
  // depth is read only where it has an owner), and only the box is scanned below (in raster order, as a
  // scan of the whole image would visit its pixels).
  std::vector<float>& zbuf = zbuf_;
  std::vector<int>& owner = owner_;
  if (owner.size() != static_cast<size_t>(w) * h) {
    zbuf.assign(static_cast<size_t>(w) * h, 0.0f);
    owner.assign(static_cast<size_t>(w) * h, -1);
  } else {
    for (int r = box_[0]; r <= box_[1]; ++r)
      std::fill(owner.begin() + static_cast<std::ptrdiff_t>(r) * w + box_[2],
                owner.begin() + static_cast<std::ptrdiff_t>(r) * w + box_[3] + 1, -1);
  }
  int r0 = h, r1 = -1, c0 = w, c1 = -1;  // the box of pixels written by this call
  const Eigen::Matrix3Xf pc = T.apply(cloud);
  for (Eigen::Index i = 0; i < pc.cols(); ++i) {
    const float z = pc(2, i);
    if (z < 1.0f || z > s_.max_depth_m) continue;
    const Eigen::Vector2d uv = cam_.project_unbounded(pc.col(i).cast<double>());
    const int c = static_cast<int>(std::lround(uv.x())), r = static_cast<int>(std::lround(uv.y()));
    if (c < 0 || r < 0 || c >= w || r >= h) continue;
    const size_t k = static_cast<size_t>(r) * w + c;
    if (owner[k] < 0 || z < zbuf[k]) {
      zbuf[k] = z;
      owner[k] = static_cast<int>(i);
      r0 = std::min(r0, r), r1 = std::max(r1, r), c0 = std::min(c0, c), c1 = std::max(c1, c);
    }
  }
  box_ = {r0, r1, c0, c1};
  edges_.clear();
  // The scanner's viewpoint in the cloud frame under T (the camera centre when the input names none).
  const Eigen::Vector3f V = (T.inverse() * scanner_cam_).cast<float>();
  // A point is on a left or right occluding contour when a point within kWin px on its row (or the rows next
  // to it) lies clearly behind it. The contour itself lies between the two (the LiDAR's last return on an
  // object is inside its silhouette by up to a beam spacing, which would pull every contour outwards and bias
  // the camera forwards), so the residual is taken halfway between them, at the foreground's range (the
  // contour moves with the foreground as the pose changes).
  constexpr int kWin = 4;
  for (int r = r0; r <= r1; ++r)
    for (int c = c0; c <= c1; ++c) {
      const size_t k = static_cast<size_t>(r) * w + c;
      if (owner[k] < 0) continue;
      int behind = -1, best = kWin + 1;
      for (int dr = -1; dr <= 1; ++dr)
        for (int dc = -kWin; dc <= kWin; ++dc) {
          const int rr = r + dr, cc = c + dc;
          if (std::abs(dc) < 1 || std::abs(dc) >= best || rr < 0 || cc < 0 || rr >= h || cc >= w) continue;
          const size_t kk = static_cast<size_t>(rr) * w + cc;
          if (owner[kk] >= 0 && zbuf[kk] > zbuf[k] * 1.25f + 0.5f) {
            behind = owner[kk];
            best = std::abs(dc);
          }
        }
      if (behind >= 0) {
        // The contour point: the bearing halfway between the two returns as the scanner saw them, at the
        // foreground's range (seen from the camera, the scanner's first background return beside an object
        // lies inside or outside the silhouette by the parallax of the camera-scanner offset).
        const Eigen::Vector3f a = cloud.col(owner[k]) - V, b = cloud.col(behind) - V;
        const float ra = a.norm();
        edges_.push_back(
            {V + ra * (a / ra + b.normalized()).normalized(), cloud.col(owner[k]), cloud.col(behind)});
      }
    }
  depth_points_.clear();
  if (with_depth && s_.depth_term_weight > 0 && depth_ok_.cols == w && depth_ok_.rows == h) {
    std::vector<int> usable;  // pixels
    for (int r = r0; r <= r1; ++r)
      for (int c = c0; c <= c1; ++c) {
        const size_t k = static_cast<size_t>(r) * w + c;
        if (owner[k] >= 0 && depth_ok_.data[k]) usable.push_back(static_cast<int>(k));
      }
    // The z-buffer of a sparse cloud lets background points show between the returns on a nearer object
    // (rings lie ~5 px apart at KITTI's resolution), where the prior sees the object: a point with one nearer
    // by more than 25 % + 0.5 m within depth_term_window_px is taken as hidden.
    const int win = std::max(0, s_.depth_term_window_px);
    const double step = std::max(1.0, static_cast<double>(usable.size()) / std::max(1, s_.depth_term_points));
    for (double i = 0; i < static_cast<double>(usable.size()); i += step) {
      const int k = usable[static_cast<size_t>(i)], r = k / w, c = k % w;
      const float z_hidden = zbuf[static_cast<size_t>(k)] * 0.75f - 0.5f;
      bool hidden = false;
      for (int rr = std::max(0, r - win); rr <= std::min(h - 1, r + win) && !hidden; ++rr)
        for (int cc = std::max(0, c - win); cc <= std::min(w - 1, c + win); ++cc) {
          const size_t kk = static_cast<size_t>(rr) * w + cc;
          if (owner[kk] >= 0 && zbuf[kk] < z_hidden) {
            hidden = true;
            break;
          }
        }
      if (!hidden) depth_points_.push_back(cloud.col(owner[static_cast<size_t>(k)]));
    }
  }
}

int ProjectiveTerms::accumulate_edges(const geometry::Pose& T, Eigen::MatrixXd& H, Eigen::VectorXd& g) const {
  int used = 0;
  const double huber = s_.edge_huber_px, inv_var = s_.edge_weight / (s_.edge_sigma_px * s_.edge_sigma_px);
  for (const auto& [c, fg, bg] : edges_) {
    // Pixel of the contour point and its Jacobian w.r.t. [w, v].
    const Eigen::Vector3d p = T * c.cast<double>();
    if (p.z() < 1.0) continue;
    const Eigen::Vector2d uv = cam_.project_unbounded(p);
    const double u = uv.x(), v = uv.y();
    if (u < 1 || v < 1 || u > cam_.width - 2 || v > cam_.height - 2) continue;
    const double r = bilinear(dt_, u, v);
    if (r >= s_.edge_truncate_px - 0.5) continue;  // no edge nearby: not informative
    const PixelJacobians pj = pixel_jacobians(cam_, p);
    const Eigen::RowVector2d grad(bilinear(dtx_, u, v), bilinear(dty_, u, v));
    const Eigen::Matrix<double, 6, 1> J = (grad * pj.du_dp * pj.dp_dxi).transpose();
    const double w = inv_var * (std::abs(r) < huber ? 1.0 : huber / std::abs(r));
    add_residual(H, g, J, r, w, 0, 0.0, nullptr);
    ++used;
  }
  return used;
}

void ProjectiveTerms::accumulate_depth(const geometry::Pose& T, const Eigen::VectorXd& log_scale,
                                       int scale_terms, Eigen::MatrixXd& H, Eigen::VectorXd& g) const {
  const double s2_rel = s_.prior_sigma_rel * s_.prior_sigma_rel;
  for (const Eigen::Vector3f& y : depth_points_) {
    const Eigen::Vector3d p = T * y.cast<double>();
    if (p.z() < s_.min_depth_m) continue;
    const Eigen::Vector2d uv = cam_.project_unbounded(p);
    const double u = uv.x(), v = uv.y();
    if (u < 1 || v < 1 || u > cam_.width - 2 || v > cam_.height - 2) continue;
    if (!depth_ok_.at<uchar>(static_cast<int>(std::lround(v)), static_cast<int>(std::lround(u)))) continue;
    const FieldTaps t = grid_.taps(u, v);
    const double logk =
        scale_terms > 1 ? field_log_scale(log_scale, t) : (scale_terms == 1 ? log_scale[0] : 0.0);
    const double r = bilinear(logd_, u, v) - logk - std::log(p.z());
    const double sigma2 = s2_rel + (s_.prior_sigma0_m / p.z()) * (s_.prior_sigma0_m / p.z());
    const double zs = std::abs(r) / std::sqrt(sigma2);
    if (zs > s_.gate_sigma) continue;
    const PixelJacobians pj = pixel_jacobians(cam_, p);
    const Eigen::RowVector2d grad(bilinear(gx_, u, v), bilinear(gy_, u, v));
    const Eigen::RowVector3d dr_dp = grad * pj.du_dp - Eigen::RowVector3d(0, 0, 1.0 / p.z());
    const Eigen::Matrix<double, 6, 1> J = (dr_dp * pj.dp_dxi).transpose();
    const double w = s_.depth_term_weight / sigma2 * (zs < s_.huber_sigma ? 1.0 : s_.huber_sigma / zs);
    add_residual(H, g, J, r, w, scale_terms, -1.0, scale_terms > 1 ? &t : nullptr);
  }
}

std::optional<Eigen::Vector2d> ProjectiveTerms::midpoint_pixel(const geometry::Pose& T,
                                                               const Eigen::Vector3f& fg,
                                                               const Eigen::Vector3f& bg) const {
  const Eigen::Vector3d a = T * fg.cast<double>(), b = T * bg.cast<double>();
  if (a.z() <= 1.0 || b.z() <= 1.0) return std::nullopt;
  const double u = 0.5 * (cam_.fx * a.x() / a.z() + cam_.fx * b.x() / b.z()) + cam_.cx;
  const double v = 0.5 * (cam_.fy * a.y() / a.z() + cam_.fy * b.y() / b.z()) + cam_.cy;
  if (u < 1 || v < 1 || u > cam_.width - 2 || v > cam_.height - 2) return std::nullopt;
  return Eigen::Vector2d(u, v);
}

double ProjectiveTerms::chamfer(const geometry::Pose& T) const {
  if (edges_.empty()) return s_.edge_truncate_px;
  double sum = 0;
  for (const auto& [c, fg, bg] : edges_) {
    const auto uv = midpoint_pixel(T, fg, bg);
    sum += uv ? bilinear(dt_, uv->x(), uv->y()) : s_.edge_truncate_px;
  }
  return sum / static_cast<double>(edges_.size());
}

ProjectiveTerms::EdgeMeans ProjectiveTerms::mean_over_edges(
    const std::vector<geometry::Pose>& poses, double max_range_m,
    const std::function<double(double, double)>& score) const {
  EdgeMeans m{std::vector<double>(poses.size(), 0.0), 0};
  if (poses.empty()) return m;
  std::vector<double> at(poses.size());
  for (const auto& [c, fg, bg] : edges_) {
    if ((poses[0] * fg.cast<double>()).z() > max_range_m) continue;
    bool inside = true;
    for (size_t k = 0; k < poses.size() && inside; ++k) {
      const auto uv = midpoint_pixel(poses[k], fg, bg);
      inside = uv.has_value();
      if (inside) at[k] = score(uv->x(), uv->y());
    }
    if (!inside) continue;
    for (size_t k = 0; k < poses.size(); ++k) m.means[k] += at[k];
    ++m.edges;
  }
  if (m.edges > 0)
    for (auto& x : m.means) x /= m.edges;
  return m;
}

double bilinear(const cv::Mat& m, double u, double v) {
  const int c = static_cast<int>(u), r = static_cast<int>(v);
  const double a = u - c, b = v - r;
  return (1 - a) * (1 - b) * m.at<float>(r, c) + a * (1 - b) * m.at<float>(r, c + 1) +
         (1 - a) * b * m.at<float>(r + 1, c) + a * b * m.at<float>(r + 1, c + 1);
}

}  // namespace i2p::engines::geometric
