#include "i2p/engines/geometric_engine.hpp"
#include "i2p/engines/verification.hpp"
#include "i2p/engines/surface_lifting.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <initializer_list>
#include <Eigen/Eigenvalues>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "i2p/geometry/metrics.hpp"
#include "i2p/solvers/point_index.hpp"

namespace i2p::engines {

namespace {

using Clock = std::chrono::steady_clock;
double us_since(Clock::time_point t0) { return std::chrono::duration<double, std::micro>(Clock::now() - t0).count(); }

// Unknowns of the refinement: the left perturbation [w, v] of T_cam_cloud (6), the prior's global log scale s_0
// (1) and, with smooth_scale, a field of log-scale offsets on a scale_grid_cols x scale_grid_rows grid of nodes
// over the image, interpolated bilinearly: log k(u, v) = s_0 + sum_j b_j(u, v) s_j. The global term is the
// prior's per-image scale error; the field absorbs its smooth low-frequency error, which otherwise bends the
// lifted surface and biases the pose (measured from the true pose, synthetic --seed 11 x 100: RTE 0.49 m without
// the field, 0.26 m with it; 0.19 m when the simulated prior has no low-frequency error at all).
constexpr int kPoseParams = 6;
constexpr int kGlobalScale = 6;  // index of s_0

// The (at most 4) field nodes a pixel depends on and their bilinear weights.
struct FieldTaps {
  std::array<int, 4> node{-1, -1, -1, -1};
  std::array<double, 4> weight{0, 0, 0, 0};
};

class ScaleGrid {
 public:
  ScaleGrid(int cols, int rows, int width_px, int height_px) : cols_(std::max(cols, 2)), rows_(std::max(rows, 2)) {
    du_ = std::max(1.0, static_cast<double>(width_px - 1)) / (cols_ - 1);
    dv_ = std::max(1.0, static_cast<double>(height_px - 1)) / (rows_ - 1);
  }
  int nodes() const { return cols_ * rows_; }
  FieldTaps taps(double u, double v) const {
    const double gu = std::clamp(u / du_, 0.0, cols_ - 1.0), gv = std::clamp(v / dv_, 0.0, rows_ - 1.0);
    const int c = std::min(static_cast<int>(gu), cols_ - 2), r = std::min(static_cast<int>(gv), rows_ - 2);
    const double a = gu - c, b = gv - r;
    FieldTaps t;
    t.node = {r * cols_ + c, r * cols_ + c + 1, (r + 1) * cols_ + c, (r + 1) * cols_ + c + 1};
    t.weight = {(1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b};
    return t;
  }
  // Neighbouring node pairs (for the smoothness prior).
  std::vector<std::pair<int, int>> edges() const {
    std::vector<std::pair<int, int>> e;
    for (int r = 0; r < rows_; ++r)
      for (int c = 0; c < cols_; ++c) {
        if (c + 1 < cols_) e.emplace_back(r * cols_ + c, r * cols_ + c + 1);
        if (r + 1 < rows_) e.emplace_back(r * cols_ + c, (r + 1) * cols_ + c);
      }
    return e;
  }

 private:
  int cols_, rows_;
  double du_ = 1, dv_ = 1;
};

// Lifted surface points with their weights and a structure mask.
struct Surface {
  Eigen::Matrix3Xf points;
  Eigen::VectorXf weights;
  std::vector<char> structure;  // above the ground by band_low_m or more (set after the ground is known)
  std::vector<FieldTaps> taps;  // each point's scale-field nodes (from its pixel)
  int field_nodes = 0;
  double pixel_noise_log = 0;  // LiftedSurface::pixel_noise_log of the prior
  bool smoothed = false;       // whether the lifting smoothed the prior (above lift_smooth_above_noise)
};

Surface lift(const data::RegistrationInput& in, const GeometricSettings& s) {
  LiftedSurface l = lift_surface(in, {s.lift_stride_px, s.min_confidence, s.min_depth_m, s.max_depth_m,
                                      s.lift_smooth_px, s.lift_smooth_log, s.lift_smooth_above_noise});
  Surface surf{std::move(l.points), std::move(l.weights), {}, {}, 0, l.pixel_noise_log, l.smoothed};
  if (s.smooth_scale) {
    const ScaleGrid grid(s.scale_grid_cols, s.scale_grid_rows, in.camera.width, in.camera.height);
    surf.field_nodes = grid.nodes();
    surf.taps.resize(static_cast<size_t>(surf.points.cols()));
    for (Eigen::Index i = 0; i < surf.points.cols(); ++i) {
      const Eigen::Vector3f x = surf.points.col(i);
      surf.taps[static_cast<size_t>(i)] = grid.taps(in.camera.fx * x.x() / x.z() + in.camera.cx, in.camera.fy * x.y() / x.z() + in.camera.cy);
    }
  }
  return surf;
}

// Bird's-eye-view raster of the (x, z) positions of structure points: occupancy 1 - exp(-count / 3), blurred.
class BevGrid {
 public:
  BevGrid(int size, double cell) : size_(size), cell_(cell) {}
  cv::Mat raster(const std::vector<Eigen::Vector2f>& xz, const std::vector<float>& w, double blur, double highpass) const {
    cv::Mat m = cv::Mat::zeros(size_, size_, CV_32F);
    for (size_t i = 0; i < xz.size(); ++i) {
      const int c = static_cast<int>(std::floor(xz[i].x() / cell_)) + size_ / 2;
      const int r = static_cast<int>(std::floor(xz[i].y() / cell_)) + size_ / 2;
      if (c >= 0 && r >= 0 && c < size_ && r < size_) m.at<float>(r, c) += w[i];
    }
    cv::Mat occ;
    cv::exp(m * (-1.0 / 3.0), occ);
    occ = 1.0 - occ;
    if (blur > 0) cv::GaussianBlur(occ, occ, cv::Size(0, 0), blur);
    if (highpass > 0) {  // band-pass: where structure is, relative to its surroundings (dense vegetation saturates)
      cv::Mat low;
      cv::GaussianBlur(occ, low, cv::Size(0, 0), highpass);
      occ -= low;
    }
    return occ;
  }
  int size() const { return size_; }
  double cell() const { return cell_; }

 private:
  int size_;
  double cell_;
};

struct Hypothesis {
  double yaw = 0;     // T_cam_cloud's rotation about y (rad)
  Eigen::Vector2d u = Eigen::Vector2d::Zero();  // the camera's ground-plane position in the cloud frame (x, z), m
  double score = 0;
};

geometry::Pose hypothesis_pose(const Hypothesis& h, double ty) {
  // Y = R^T (X - t)  =>  the camera centre in the cloud frame is u = -R^T t, so t = -R u.
  const geometry::Pose R = geometry::Pose::from_yaw_y(h.yaw, Eigen::Vector3d::Zero());
  const Eigen::Vector3d t = -(R * Eigen::Vector3d(h.u.x(), 0, h.u.y()));
  return geometry::Pose(R.quaternion(), Eigen::Vector3d(t.x(), ty, t.z()));
}

struct IcpResult {
  geometry::Pose T_cam_cloud;
  // [s_0, s_1..s_M]: prior depth = k * true depth with log k = s_0 + sum_j b_j s_j (empty: k = 1).
  Eigen::VectorXd log_scale;
  double fitness = 0;
  int iterations = 0;
  // Variance inflation of the heading in the last step's normal equations: (H^-1)_yy H_yy with the field's
  // priors, i.e. how much the other unknowns (above all the scale field) can absorb a turn about the camera's
  // y axis. 1: the heading is independent of them; KITTI 000000 (a facade seen head-on) 13-42, other KITTI
  // frames and synthetic scenes 3-10 (measured with the error model at 0.06; at 0.03 a few reach 12).
  double yaw_vif = 1;
};

// log k = s_0 + sum_j b_j s_j at a pixel with field taps t (log_scale = [s_0, s_1..s_M]).
double field_log_scale(const Eigen::VectorXd& log_scale, const FieldTaps& t) {
  double v = log_scale[0];
  for (int q = 0; q < 4; ++q) v += t.weight[q] * log_scale[1 + t.node[q]];
  return v;
}

// log k of surface point i.
double log_scale_of(const Surface& surf, const Eigen::VectorXd& log_scale, Eigen::Index i) {
  if (log_scale.size() == 0) return 0.0;
  if (surf.field_nodes > 0 && log_scale.size() == 1 + surf.field_nodes) return field_log_scale(log_scale, surf.taps[static_cast<size_t>(i)]);
  return log_scale[0];
}

// Unit normals of LiDAR points by PCA of their `neighbours` nearest points, computed on first use. A point whose
// neighbourhood is a line (middle eigenvalue below min_ratio x the largest: a single scan ring, common beyond
// ~20 m where rings lie further apart than the points along them) has no defined normal: normal() returns zero
// and the refinement skips it.
class NormalCache {
 public:
  NormalCache(const solvers::PointIndex& index, int neighbours, double min_ratio)
      : index_(index), neighbours_(std::max(3, neighbours)), min_ratio_(static_cast<float>(min_ratio)),
        normals_(3, index.points().cols()), done_(static_cast<size_t>(index.points().cols()), 0) {}
  Eigen::Vector3f normal(int j) {
    if (!done_[static_cast<size_t>(j)]) {
      const auto nn = index_.nearest_k(index_.points().col(j), neighbours_);
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (int k : nn) mean += index_.points().col(k).cast<double>();
      mean /= static_cast<double>(nn.size());
      Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
      for (int k : nn) {
        const Eigen::Vector3d d = index_.points().col(k).cast<double>() - mean;
        cov += d * d.transpose();
      }
      // The closed-form 3x3 solver (in double): the same normals as the iterative one at a fraction of its cost.
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
      es.computeDirect(cov);
      normals_.col(j) = es.eigenvectors().col(0).cast<float>();
      if (es.eigenvalues()[1] < min_ratio_ * es.eigenvalues()[2]) normals_.col(j).setZero();  // ascending order
      done_[static_cast<size_t>(j)] = 1;
    }
    return normals_.col(j);
  }

 private:
  const solvers::PointIndex& index_;
  int neighbours_;
  float min_ratio_;
  Eigen::Matrix3Xf normals_;
  std::vector<char> done_;
};

// The pixel of a camera-frame point p (z > 0) and its Jacobians: du_dp (2x3) and dp_dxi = [-[p]x | I] (3x6),
// for the left perturbation [w, v] of T_cam_cloud.
struct PixelJacobians {
  Eigen::Matrix<double, 2, 3> du_dp;
  Eigen::Matrix<double, 3, 6> dp_dxi;
};
PixelJacobians pixel_jacobians(const geometry::PinholeCamera& cam, const Eigen::Vector3d& p) {
  PixelJacobians j;
  j.du_dp << cam.fx / p.z(), 0, -cam.fx * p.x() / (p.z() * p.z()), 0, cam.fy / p.z(), -cam.fy * p.y() / (p.z() * p.z());
  j.dp_dxi << 0, p.z(), -p.y(), 1, 0, 0, -p.z(), 0, p.x(), 0, 1, 0, p.y(), -p.x(), 0, 0, 0, 1;
  return j;
}

// Adds one residual r with weight w to the normal equations: pose Jacobian J (the first 6 unknowns) and, where
// the refinement estimates the scale (scale_terms > 0), d r / d s_0 = ds0 and d r / d s_j = ds0 b_j at the
// field's taps (null: s_0 only). Only the pose-scale block above the diagonal is filled; refine mirrors it.
void add_residual(Eigen::MatrixXd& H, Eigen::VectorXd& g, const Eigen::Matrix<double, 6, 1>& J, double r, double w,
                  int scale_terms, double ds0, const FieldTaps* taps) {
  H.topLeftCorner<6, 6>() += w * J * J.transpose();
  g.head<6>() += w * J * r;
  if (scale_terms <= 0) return;
  std::array<int, 5> idx{};
  std::array<double, 5> jsc{};
  int m = 0;
  idx[m] = kGlobalScale;
  jsc[m++] = ds0;
  if (taps)
    for (int tap = 0; tap < 4; ++tap) {
      idx[m] = kGlobalScale + 1 + taps->node[tap];
      jsc[m++] = ds0 * taps->weight[tap];
    }
  for (int e = 0; e < m; ++e) {
    H.block<6, 1>(0, idx[e]) += w * J * jsc[e];
    for (int f = 0; f < m; ++f) H(idx[e], idx[f]) += w * jsc[e] * jsc[f];
    g[idx[e]] += w * jsc[e] * r;
  }
}

// The projective (2D-3D) terms of the final refinement, both read from the LiDAR cloud projected under the
// current pose (one z-buffer per selection):
// - Edges: occluding edges of the LiDAR cloud should fall on the depth edges of the prior, whose image
//   positions are exact even where its depths are not (in the spirit of Levinson & Thrun, "Automatic online
//   calibration of cameras and lasers", RSS 2013). The residual of an edge point is the distance (px) from its
//   projection to the nearest prior edge, read from a distance transform; it constrains the pose through the
//   image's angles rather than the prior's metric depth.
// - Depth (GeometricSettings::depth_term_weight): each visible LiDAR point y projects to a pixel u, where the
//   prior predicts its log depth up to the scale field,
//     r = log D(u) - log k(u) - log z,   z = (T y)_z,   log k(u) = s_0 + sum_j b_j(u) s_j,
//   sigma = sqrt(prior_sigma_rel^2 + (prior_sigma0_m / z)^2) in log depth. Its correspondence is the ray (no
//   nearest-neighbour search) and it models the prior's error where it lives, along the ray in log depth (the
//   RMDE's view of a depth prior, paper Sec. III-B, used here as a measurement rather than a feature).
class ProjectiveTerms {
 public:
  ProjectiveTerms(const data::RegistrationInput& in, const GeometricSettings& s)
      : cam_(in.camera),
        scanner_cam_(s.edge_scanner_origin && in.scanner_origin_cam_m ? *in.scanner_origin_cam_m : Eigen::Vector3d::Zero()),
        grid_(s.scale_grid_cols, s.scale_grid_rows, in.camera.width, in.camera.height),
        s_(s) {
    const int w = in.prior.width(), h = in.prior.height();
    logd_.create(h, w, CV_32F);
    for (int r = 0; r < h; ++r)
      for (int c = 0; c < w; ++c) logd_.at<float>(r, c) = std::log(std::max(in.prior.depth_m.at(c, r), 0.1f));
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
          const float d = in.prior.depth_m.at(c, r);
          usable.at<uchar>(r, c) = d >= s.min_depth_m && d <= s.max_depth_m && in.prior.confidence.at(c, r) >= s.min_confidence ? 255 : 0;
        }
      const float gmax = static_cast<float>(s.depth_term_max_gradient);
      const cv::Mat smooth = (cv::abs(gx_) <= gmax) & (cv::abs(gy_) <= gmax) & usable;
      cv::erode(smooth, depth_ok_, cv::Mat::ones(3, 3, CV_8U));
    }
  }

  // Foreground points at occluding edges of the cloud seen from pose T (a z-buffer at the image's size) and, with
  // the depth term and with_depth, at most depth_term_points of the visible points on its usable pixels (evenly
  // in the image).
  void select(const Eigen::Matrix3Xf& cloud, const geometry::Pose& T, bool with_depth = true) {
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
        std::fill(owner.begin() + static_cast<std::ptrdiff_t>(r) * w + box_[2], owner.begin() + static_cast<std::ptrdiff_t>(r) * w + box_[3] + 1, -1);
    }
    int r0 = h, r1 = -1, c0 = w, c1 = -1;  // the box of pixels written by this call
    const Eigen::Matrix3Xf pc = T.apply(cloud);
    for (Eigen::Index i = 0; i < pc.cols(); ++i) {
      const float z = pc(2, i);
      if (z < 1.0f || z > s_.max_depth_m) continue;
      const int c = static_cast<int>(std::lround(cam_.fx * pc(0, i) / z + cam_.cx));
      const int r = static_cast<int>(std::lround(cam_.fy * pc(1, i) / z + cam_.cy));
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
          edges_.push_back({V + ra * (a / ra + b.normalized()).normalized(), cloud.col(owner[k]), cloud.col(behind)});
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

  // Adds the edge residuals' normal equations for the left perturbation [w, v] of T (the first 6 unknowns).
  int accumulate_edges(const geometry::Pose& T, Eigen::MatrixXd& H, Eigen::VectorXd& g) const {
    int used = 0;
    const double huber = s_.edge_huber_px, inv_var = s_.edge_weight / (s_.edge_sigma_px * s_.edge_sigma_px);
    for (const auto& [c, fg, bg] : edges_) {
      // Pixel of the contour point and its Jacobian w.r.t. [w, v].
      const Eigen::Vector3d p = T * c.cast<double>();
      if (p.z() < 1.0) continue;
      const double u = cam_.fx * p.x() / p.z() + cam_.cx, v = cam_.fy * p.y() / p.z() + cam_.cy;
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
  size_t size() const { return edges_.size(); }

  // Adds the depth residuals' normal equations: the pose (the first 6 unknowns) and, where the refinement
  // estimates the scale (scale_terms 1, or 1 + the field's nodes), s_0 and the nodes after it. Jacobians:
  // dr/dxi = (grad log D(u) du/dp - [0 0 1/z]) [-[p]x | I], dr/ds_0 = -1, dr/ds_j = -b_j(u).
  void accumulate_depth(const geometry::Pose& T, const Eigen::VectorXd& log_scale, int scale_terms, Eigen::MatrixXd& H,
                        Eigen::VectorXd& g) const {
    const double s2_rel = s_.prior_sigma_rel * s_.prior_sigma_rel;
    for (const Eigen::Vector3f& y : depth_points_) {
      const Eigen::Vector3d p = T * y.cast<double>();
      if (p.z() < s_.min_depth_m) continue;
      const double u = cam_.fx * p.x() / p.z() + cam_.cx, v = cam_.fy * p.y() / p.z() + cam_.cy;
      if (u < 1 || v < 1 || u > cam_.width - 2 || v > cam_.height - 2) continue;
      if (!depth_ok_.at<uchar>(static_cast<int>(std::lround(v)), static_cast<int>(std::lround(u)))) continue;
      const FieldTaps t = grid_.taps(u, v);
      const double logk = scale_terms > 1 ? field_log_scale(log_scale, t) : (scale_terms == 1 ? log_scale[0] : 0.0);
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

  // Mean truncated distance (px) from the selected edges, projected under T, to the prior's edges: a chamfer
  // score that reads bearings only, so the prior's scale error does not move its minimum. Edges that leave the
  // image count as the truncation distance. It scores slides of metres (the slide search), where the midpoint
  // of the two returns' projections works better than the contour point the refinement uses (measured, poor
  // prior, synthetic --seed 7 x 200, 10 edge steps: 67.0 % Acc with the contour point, 71.5 % with the midpoint).
  double chamfer(const geometry::Pose& T) const {
    if (edges_.empty()) return s_.edge_truncate_px;
    double sum = 0;
    for (const auto& [c, fg, bg] : edges_) {
      const Eigen::Vector3d a = T * fg.cast<double>(), b = T * bg.cast<double>();
      double d = s_.edge_truncate_px;
      if (a.z() > 1.0 && b.z() > 1.0) {
        const double u = 0.5 * (cam_.fx * a.x() / a.z() + cam_.fx * b.x() / b.z()) + cam_.cx;
        const double v = 0.5 * (cam_.fy * a.y() / a.z() + cam_.fy * b.y() / b.z()) + cam_.cy;
        if (u >= 1 && v >= 1 && u <= cam_.width - 2 && v <= cam_.height - 2) d = bilinear(dt_, u, v);
      }
      sum += d;
    }
    return sum / static_cast<double>(edges_.size());
  }

 private:
  static double bilinear(const cv::Mat& m, double u, double v) {
    const int c = static_cast<int>(u), r = static_cast<int>(v);
    const double a = u - c, b = v - r;
    return (1 - a) * (1 - b) * m.at<float>(r, c) + a * (1 - b) * m.at<float>(r, c + 1) + (1 - a) * b * m.at<float>(r + 1, c) +
           a * b * m.at<float>(r + 1, c + 1);
  }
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
  std::vector<float> zbuf_;              // select's z-buffer (m), one per pixel, valid where owner_ >= 0
  std::vector<int> owner_;               // the cloud point seen at each pixel (-1: none)
  std::array<int, 4> box_{0, -1, 0, -1};  // rows r0..r1, columns c0..c1 that select wrote last (empty)
};

// Refinement by Gauss-Newton on point-to-plane residuals with the prior's error model. A surface point
// x = D(u) d~ (camera frame) is metric up to the prior's global scale k: a = x / k. Its nearest LiDAR point y
// (normal n, both in the cloud frame) predicts p = R y + t in the camera frame, and
//   r = n_cam . (a - p),   var(r) = (sigma_rel |a| (n_cam . d))^2 + sigma_0^2,
// i.e. the prior errs along its ray d (monocular depth error grows with depth), little across it.
// Unknowns: T_cam_cloud (left perturbation [w, v]) and s = log k; Jacobians J_w = n x a, J_v = -n, J_s = -n . a.
// Residuals are Huber-weighted in units of their sigma and gated at gate_sigma (and at a shrinking metric gate).
IcpResult refine(const Surface& surf, const std::vector<Eigen::Index>& subset, const solvers::PointIndex& cloud,
                 NormalCache& normals, const geometry::Pose& T0, const Eigen::VectorXd& log_scale0, int iterations,
                 const GeometricSettings& s, ProjectiveTerms* projective = nullptr) {
  // Scale unknowns: none, s_0, or s_0 and the field's nodes.
  const int scale_terms = s.estimate_scale ? 1 + surf.field_nodes : 0;
  IcpResult res{T0, Eigen::VectorXd::Zero(scale_terms), 0, 0};
  if (log_scale0.size() == scale_terms) res.log_scale = log_scale0;
  const int P = kPoseParams + scale_terms;
  const double field_var = s.scale_field_log_std * s.scale_field_log_std;
  // Neighbouring node pairs of the field (its layout only; the image size does not matter here).
  const auto field_pairs = surf.field_nodes > 0 ? ScaleGrid(s.scale_grid_cols, s.scale_grid_rows, 2, 2).edges()
                                                : std::vector<std::pair<int, int>>{};
  Eigen::MatrixXd H_last;  // the last step's normal equations, undamped
  // Each subset point's match in the previous step (-1: none), the seed of its next search (same answers, fewer
  // tree cells visited: the pose moves little between steps).
  std::vector<int> match(subset.size(), -1);
  for (int it = 0; it < iterations; ++it) {
    const double frac = iterations > 1 ? static_cast<double>(it) / (iterations - 1) : 1.0;
    const double gate = s.icp_gate_start_m * std::pow(s.icp_gate_end_m / s.icp_gate_start_m, frac);
    const geometry::Pose Tinv = res.T_cam_cloud.inverse();
    const Eigen::Matrix3d R = res.T_cam_cloud.rotation();
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(P, P);
    Eigen::VectorXd g = Eigen::VectorXd::Zero(P);
    int used = 0;
    for (size_t m = 0; m < subset.size(); ++m) {
      const Eigen::Index k = subset[m];
      const Eigen::Vector3d x = surf.points.col(k).cast<double>();
      const Eigen::Vector3d a = x * std::exp(-log_scale_of(surf, res.log_scale, k));
      const Eigen::Vector3d q = Tinv * a;
      const double max_dist = gate * std::max(1.0, a.norm() / 10.0);
      const int j = cloud.nearest(q.cast<float>(), static_cast<float>(max_dist * max_dist), match[m]).first;
      if (j < 0) continue;  // nothing within the gate
      match[m] = j;
      const Eigen::Vector3d n = R * normals.normal(j).cast<double>();
      if (n.squaredNorm() < 0.5) continue;  // no defined normal (NormalCache)
      const Eigen::Vector3d p = res.T_cam_cloud * cloud.points().col(j).cast<double>();
      const double r = n.dot(a - p);
      const double along = s.prior_sigma_rel * a.norm() * n.dot(a.normalized());
      const double sigma = std::sqrt(along * along + s.prior_sigma0_m * s.prior_sigma0_m);
      const double z = std::abs(r) / sigma;
      if (z > s.gate_sigma) continue;
      const double w = surf.weights[k] / (sigma * sigma) * (z < s.huber_sigma ? 1.0 : s.huber_sigma / z);
      Eigen::Matrix<double, 6, 1> Jp;
      Jp << n.cross(a), -n;
      // Scale Jacobians are sparse: d r / d s_m = -(n . a) b_m (b_0 = 1).
      add_residual(H, g, Jp, r, w, scale_terms, -n.dot(a), surf.field_nodes > 0 ? &surf.taps[static_cast<size_t>(k)] : nullptr);
      ++used;
    }
    if (projective) {
      if (it % 3 == 0) projective->select(cloud.points(), res.T_cam_cloud);
      projective->accumulate_edges(res.T_cam_cloud, H, g);
      if (s.depth_term_weight > 0) projective->accumulate_depth(res.T_cam_cloud, res.log_scale, scale_terms, H, g);
    }
    res.iterations = it + 1;
    if (used < 20) break;
    H.bottomLeftCorner(scale_terms, 6) = H.topRightCorner(6, scale_terms).transpose();
    // The field's nodes: a zero-mean Gaussian prior (scale_field_log_std) and a smoothness prior between
    // neighbours (the same std), so that nodes without points stay put.
    if (surf.field_nodes > 0 && scale_terms > 0) {
      for (int j = 0; j < surf.field_nodes; ++j) {
        const int i = kGlobalScale + 1 + j;
        H(i, i) += 1.0 / field_var;
        g[i] += res.log_scale[1 + j] / field_var;
      }
      for (const auto& [a_, b_] : field_pairs) {
        const int i = kGlobalScale + 1 + a_, k2 = kGlobalScale + 1 + b_;
        const double d = res.log_scale[1 + a_] - res.log_scale[1 + b_];
        H(i, i) += 1.0 / field_var;
        H(k2, k2) += 1.0 / field_var;
        H(i, k2) -= 1.0 / field_var;
        H(k2, i) -= 1.0 / field_var;
        g[i] += d / field_var;
        g[k2] -= d / field_var;
      }
    }
    H_last = H;  // for IcpResult::yaw_vif
    H.diagonal() += 1e-6 * Eigen::VectorXd::Ones(P) + 1e-3 * H.diagonal();  // Levenberg damping
    const Eigen::VectorXd dx = -H.ldlt().solve(g);
    if (!dx.allFinite()) break;
    const geometry::Pose dT = geometry::Pose::from_axis_angle(dx.head<3>(), dx.segment<3>(3));
    res.T_cam_cloud = dT * res.T_cam_cloud;
    if (scale_terms > 0) {
      res.log_scale += dx.tail(scale_terms);
      res.log_scale[0] = std::clamp(res.log_scale[0], std::log(s.min_scale), std::log(s.max_scale));
    }
    if (dx.head<6>().norm() < 1e-6) break;
  }
  if (H_last.size() > 0) {  // dx's rotation is left-multiplied, so unknown 1 is the yaw about the camera's y axis
    Eigen::VectorXd e_yaw = Eigen::VectorXd::Zero(P);
    e_yaw[1] = 1;
    H_last.diagonal().array() += 1e-9;
    res.yaw_vif = H_last.ldlt().solve(e_yaw)[1] * H_last(1, 1);
  }
  // Fitness: share of the subset's structure points (the ground fits anywhere) within inlier_m of the cloud
  // (the tolerance grows with depth beyond 10 m, as the prior's error does).
  const geometry::Pose Tinv = res.T_cam_cloud.inverse();
  int inliers = 0, counted = 0;
  for (size_t m = 0; m < subset.size(); ++m) {
    const Eigen::Index k = subset[m];
    if (!surf.structure[static_cast<size_t>(k)]) continue;
    const Eigen::Vector3d a = surf.points.col(k).cast<double>() * std::exp(-log_scale_of(surf, res.log_scale, k));
    const double tol = s.inlier_m * std::max(1.0, a.norm() / 10.0);
    ++counted;
    if (cloud.any_within((Tinv * a).cast<float>(), static_cast<float>(tol * tol), match[m])) ++inliers;
  }
  res.fitness = counted == 0 ? 0.0 : static_cast<double>(inliers) / counted;
  return res;
}

std::vector<Eigen::Index> even_subset(Eigen::Index n, int count) {
  std::vector<Eigen::Index> idx;
  if (n <= 0) return idx;
  const double step = std::max(1.0, static_cast<double>(n) / count);
  for (double i = 0; i < static_cast<double>(n); i += step) idx.push_back(static_cast<Eigen::Index>(i));
  return idx;
}

// T with the camera moved forward by d_m along its optical axis (camera-frame points move by -d_m along z).
geometry::Pose slid_along_axis(const geometry::Pose& T, double d_m) {
  return geometry::Pose(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, -d_m)) * T;
}

// T with the camera turned by yaw_deg about its own y axis (its centre stays put).
geometry::Pose turned_about_camera(const geometry::Pose& T, double yaw_deg) {
  return geometry::Pose::from_yaw_y(yaw_deg * M_PI / 180.0, Eigen::Vector3d::Zero()) * T;
}

// Whether T is within rte_m metres and rre_deg degrees (geodesic) of any of the poses.
bool near_any(const geometry::Pose& T, const std::vector<geometry::Pose>& poses, double rte_m, double rre_deg) {
  return std::any_of(poses.begin(), poses.end(), [&](const geometry::Pose& F) {
    const auto e = geometry::pose_error(T, F);
    return e.rte_m < rte_m && e.rre_geodesic_deg < rre_deg;
  });
}

class GeometricEngine final : public SequentialEngine {
 public:
  explicit GeometricEngine(GeometricSettings s) : s_(s) {}
  std::string name() const override { return "geometric"; }

 private:
  RegistrationResult register_one(const data::RegistrationInput& in) const override {
    RegistrationResult res;
    res.T_cam_cloud = in.T_cam_cloud_init.value_or(geometry::Pose{});
    if (res.status = require_prior(in, name()); !res.status.ok()) return res;
    if (in.cloud.size() < 100) return res;  // too little to register: not confident
    auto t0 = Clock::now();
    Surface surf = lift(in, s_);
    res.stages.push_back({"lift", us_since(t0)});
    // The prior's measured pixel noise and whether it was smoothed, on every result: what to read when a new
    // depth network's maps are first served (is the smoothing's threshold between its clean and noisy maps?).
    res.diagnostics.insert(res.diagnostics.end(),
                           {{kDiagnosticPriorPixelNoise, surf.pixel_noise_log}, {kDiagnosticPriorSmoothed, surf.smoothed ? 1.0 : 0.0}});
    if (surf.points.cols() < 100) return res;

    // Global search over heading and ground-plane translation (bird's-eye-view correlation by FFT).
    t0 = Clock::now();
    const double gy_surface = ground_height_y(surf.points), gy_cloud = ground_height_y(in.cloud.xyz_m);
    surf.structure.resize(static_cast<size_t>(surf.points.cols()));
    for (Eigen::Index i = 0; i < surf.points.cols(); ++i)
      surf.structure[static_cast<size_t>(i)] = gy_surface - surf.points(1, i) >= s_.band_low_m;
    const BevGrid grid(s_.bev_size, s_.bev_cell_m);
    std::vector<Eigen::Vector2f> cloud_xz, surf_xz;
    std::vector<float> cloud_w, surf_w;
    for (Eigen::Index i = 0; i < in.cloud.size(); ++i) {
      const double h = gy_cloud - in.cloud.xyz_m(1, i);
      if (h >= s_.band_low_m && h <= s_.band_high_m) {
        cloud_xz.emplace_back(in.cloud.xyz_m(0, i), in.cloud.xyz_m(2, i));
        cloud_w.push_back(1.0f);
      }
    }
    // Heights above each one's own ground; the prior's few per cent of scale error barely moves the band.
    for (Eigen::Index i = 0; i < surf.points.cols(); ++i) {
      const double h = gy_surface - surf.points(1, i);
      if (h >= s_.band_low_m && h <= s_.band_high_m) {
        surf_xz.emplace_back(surf.points(0, i), surf.points(2, i));
        surf_w.push_back(surf.weights[i]);
      }
    }
    std::vector<Hypothesis> hyps;
    std::vector<Hypothesis> reserve_hyps;  // peaks beyond `candidates`, for the wider rescue
    if (s_.global_search && surf_xz.size() >= 20 && cloud_xz.size() >= 20) {
      hyps = global_search(grid, cloud_xz, cloud_w, surf_xz, surf_w, s_.candidates + std::max(0, s_.rescue_peaks));
      if (static_cast<int>(hyps.size()) > s_.candidates) {
        reserve_hyps.assign(hyps.begin() + s_.candidates, hyps.end());
        hyps.resize(static_cast<size_t>(s_.candidates));
      }
    }
    res.stages.push_back({"global_search", us_since(t0)});
    if (hyps.empty() && !in.T_cam_cloud_init) return res;

    // Refinement of each hypothesis, then of the best one.
    t0 = Clock::now();
    const solvers::PointIndex index(in.cloud.xyz_m);
    NormalCache normals(index, s_.normal_neighbours, s_.normal_min_ratio);
    res.stages.push_back({"index", us_since(t0)});
    t0 = Clock::now();
    const auto coarse = even_subset(surf.points.cols(), s_.candidate_points);
    // Initial height: the two grounds coincide (X = R Y + t with R about y, so t_y = ground_cam - ground_cloud).
    const double ty0 = gy_surface - gy_cloud;
    std::vector<geometry::Pose> starts;
    if (in.T_cam_cloud_init) starts.push_back(*in.T_cam_cloud_init);
    for (const auto& h : hyps) starts.push_back(hypothesis_pose(h, ty0));
    std::vector<IcpResult> refined;
    for (const auto& T : starts) refined.push_back(refine(surf, coarse, index, normals, T, Eigen::VectorXd(), s_.candidate_iterations, s_));
    size_t best = 0;
    for (size_t i = 1; i < refined.size(); ++i)
      if (refined[i].fitness > refined[best].fitness) best = i;
    // Slide search: corridors (streets) let the ICP settle several metres along the camera's axis, where the
    // walls still fit. The projected occluding edges of the cloud (poles, trees, car ends) do not: the shift
    // along the optical axis with the lowest edge chamfer is kept.
    geometry::Pose T_start = refined[best].T_cam_cloud;
    std::unique_ptr<ProjectiveTerms> projective;
    if (s_.edge_iterations > 0 || s_.slide_search_m > 0) projective = std::make_unique<ProjectiveTerms>(in, s_);
    if (s_.slide_search_m > 0 && s_.slide_step_m > 0) {
      projective->select(in.cloud.xyz_m, T_start, /*with_depth=*/false);  // the chamfer reads the edges only
      double best_score = projective->chamfer(T_start);
      const geometry::Pose T0 = T_start;
      for (double d = -s_.slide_search_m; d <= s_.slide_search_m + 1e-9; d += s_.slide_step_m) {
        const geometry::Pose Td = slid_along_axis(T0, d);
        const double sc = projective->chamfer(Td);
        if (sc < best_score - 1e-9) {
          best_score = sc;
          T_start = Td;
        }
      }
    }
    const auto fine = even_subset(surf.points.cols(), s_.icp_points);
    res.stages.push_back({"candidates", us_since(t0)});
    // Starts screened in full: the chosen candidate, its slide when the slide search moved it, and the next
    // distinct candidates by fitness (GeometricSettings::final_candidates).
    std::vector<geometry::Pose> finals{refined[best].T_cam_cloud};
    std::vector<std::pair<geometry::Pose, double>> screened_agreements;  // every screened start's pose and agreement (the flag's rival)
    if (geometry::pose_error(T_start, refined[best].T_cam_cloud).rte_m > 0.75) finals.push_back(T_start);
    // The runners-up by fitness that are different poses (a street seen the other way round fits nearly as well).
    std::vector<size_t> by_fitness(refined.size());
    for (size_t i = 0; i < by_fitness.size(); ++i) by_fitness[i] = i;
    std::stable_sort(by_fitness.begin(), by_fitness.end(), [&](size_t a, size_t b) { return refined[a].fitness > refined[b].fitness; });
    {
      int extra = 0;
      for (size_t i : by_fitness) {
        if (extra + 1 >= s_.final_candidates) break;
        if (near_any(refined[i].T_cam_cloud, finals, 2.0, 10.0)) continue;
        finals.push_back(refined[i].T_cam_cloud);
        ++extra;
      }
    }
    // Each start: screen_iterations ICP steps on screen_points points, then the prior's agreement (with the
    // estimated scale); the winner gets the edge refinement on icp_points points (one plain ICP step when
    // edge_iterations is 0).
    const auto screen = even_subset(surf.points.cols(), std::max(100, s_.screen_points));
    IcpResult final_fit;
    PriorAgreement agree;
    // Screens start T; it replaces the current winner when the prior agrees with it by more than `margin`.
    auto screen_start = [&](const geometry::Pose& T, bool first, double margin) {
      IcpResult fit = refine(surf, screen, index, normals, T, refined[best].log_scale, s_.screen_iterations, s_);
      const PriorAgreement a = agreement(in, gy_cloud, fit, 2000);
      screened_agreements.emplace_back(fit.T_cam_cloud, a.share);
      if (first || a.share > agree.share + margin) {
        final_fit = std::move(fit);
        agree = a;
      }
    };
    // Gives start T a candidate's quick refinement; screens the result when the prior then agrees with it by
    // more than `threshold`, replacing the winner by rescue_margin (the slide check's and the rescue's starts).
    auto quick_then_screen = [&](const geometry::Pose& T, double threshold) {
      const IcpResult quick = refine(surf, coarse, index, normals, T, final_fit.log_scale, s_.candidate_iterations, s_);
      if (agreement(in, gy_cloud, quick, 2000).share > threshold) screen_start(quick.T_cam_cloud, false, s_.rescue_margin);
    };
    t0 = Clock::now();
    for (size_t i = 0; i < finals.size(); ++i) screen_start(finals[i], i == 0, 0.0);
    res.stages.push_back({"refine", us_since(t0)});
    // Turn check (GeometricSettings::turn_check_vif): where the heading is weakly held apart from the scale
    // field, the winner turned by -+rescue_yaw_deg is screened even though the prior agrees with it.
    if (final_fit.yaw_vif >= s_.turn_check_vif && agree.share >= s_.min_agreement && s_.rescue_yaw_deg > 0) {
      t0 = Clock::now();
      const geometry::Pose T0 = final_fit.T_cam_cloud;
      for (double sign : {-1.0, 1.0})
        screen_start(turned_about_camera(T0, sign * s_.rescue_yaw_deg), false, s_.turn_check_margin);
      res.stages.push_back({"turn_check", us_since(t0)});
    }
    // Slide check (GeometricSettings::slide_check_below): where the prior agrees, but not by much, the winner
    // slid by -+slide_check_m gets a quick refinement (like a candidate's); one the prior agrees with more is
    // screened in full and replaces the winner by rescue_margin.
    if (agree.share >= s_.min_agreement && agree.share < s_.slide_check_below && s_.slide_check_m > 0) {
      t0 = Clock::now();
      const geometry::Pose T0 = final_fit.T_cam_cloud;
      for (double sign : {-1.0, 1.0}) quick_then_screen(slid_along_axis(T0, sign * s_.slide_check_m), agree.share);
      res.stages.push_back({"slide_check", us_since(t0)});
    }
    // Rescue (GeometricSettings::rescue_starts): when the prior disagrees with the winner, the truth is usually
    // among the starts not yet screened: a slide of the winner along the optical axis (a street lets the ICP
    // settle metres away), a turn of a few degrees, or the other candidates of the global search. Each is
    // quick-refined, then screened as above where the prior nearly agrees (rescue_quick_slack); one replaces
    // the winner only when the prior agrees with it clearly more (rescue_margin).
    if (s_.rescue_starts > 0 && agree.share < s_.min_agreement) {
      t0 = Clock::now();
      std::vector<geometry::Pose> extra_starts;
      auto is_new = [&](const geometry::Pose& T) { return !near_any(T, finals, 1.0, 5.0) && !near_any(T, extra_starts, 1.0, 5.0); };
      // Slides by -+rescue_slide_m, -+2 rescue_slide_m, -+4 rescue_slide_m, ... (rescue_slides in all).
      // Neither the edge chamfer's minima nor the agreement's maxima along the axis found the right slide as
      // often: the ICP from a slid start must first settle the heading (synthetic --seed 7 x 200: 98.0 and
      // 97.0 % against 99.0 %).
      const geometry::Pose T0 = final_fit.T_cam_cloud;
      for (int k = 0; k < s_.rescue_slides; ++k) {
        const double d = (k % 2 == 0 ? -1.0 : 1.0) * std::ldexp(s_.rescue_slide_m, k / 2);
        if (const geometry::Pose Td = slid_along_axis(T0, d); is_new(Td)) extra_starts.push_back(Td);
      }
      // The winner turned by -+rescue_yaw_deg about the camera's centre (a facade seen head-on holds the ICP a
      // few degrees off in heading where the scale field tilts the wall back: KITTI 000000). Not filtered by
      // is_new, whose 5-degree tolerance would call them the winner.
      if (s_.rescue_yaw_deg > 0)
        for (double sign : {-1.0, 1.0})
          extra_starts.push_back(turned_about_camera(T0, sign * s_.rescue_yaw_deg));
      for (size_t i : by_fitness) {
        if (static_cast<int>(extra_starts.size()) >= s_.rescue_starts) break;
        if (is_new(refined[i].T_cam_cloud)) extra_starts.push_back(refined[i].T_cam_cloud);
      }
      if (static_cast<int>(extra_starts.size()) > s_.rescue_starts) extra_starts.resize(static_cast<size_t>(s_.rescue_starts));
      // Each start first gets a candidate's quick refinement; only those the prior then agrees with nearly as
      // much as with the winner (within rescue_quick_slack) are screened in full.
      for (const auto& T : extra_starts) {
        if (s_.rescue_quick_slack < 0) {
          screen_start(T, false, s_.rescue_margin);
          continue;
        }
        quick_then_screen(T, agree.share - s_.rescue_quick_slack);
      }
      res.stages.push_back({"rescue", us_since(t0)});
      // Wider rescue (GeometricSettings::rescue_peaks): the global search's next peaks, refined like the
      // candidates, then the distinct ones screened.
      if (agree.share < s_.min_agreement && !reserve_hyps.empty()) {
        t0 = Clock::now();
        std::vector<geometry::Pose> screened = finals;
        screened.insert(screened.end(), extra_starts.begin(), extra_starts.end());
        for (const auto& h : reserve_hyps) {
          const IcpResult fit = refine(surf, coarse, index, normals, hypothesis_pose(h, ty0), Eigen::VectorXd(),
                                       s_.candidate_iterations, s_);
          if (near_any(fit.T_cam_cloud, screened, 1.0, 5.0)) continue;
          screened.push_back(fit.T_cam_cloud);
          // Like the rescue's starts: screened in full only when the prior nearly agrees after the quick refinement.
          if (s_.rescue_quick_slack >= 0 && agreement(in, gy_cloud, fit, 2000).share <= agree.share - s_.rescue_quick_slack) continue;
          screen_start(fit.T_cam_cloud, false, s_.rescue_margin);
        }
        res.stages.push_back({"rescue_peaks", us_since(t0)});
      }
    }
    t0 = Clock::now();
    final_fit = refine(surf, fine, index, normals, final_fit.T_cam_cloud, final_fit.log_scale, std::max(1, s_.edge_iterations), s_,
                       s_.edge_iterations > 0 ? projective.get() : nullptr);
    if (s_.edge_iterations > 0) res.stages.push_back({"edge_refine", us_since(t0)});
    agree = agreement(in, gy_cloud, final_fit, 4000);

    res.T_cam_cloud = final_fit.T_cam_cloud;
    res.fitness = final_fit.fitness;
    res.iterations = final_fit.iterations;
    t0 = Clock::now();
    res.confident = agree.tested >= s_.min_agreement_points && agree.share > 0 &&
                    score_says_confident(in, gy_cloud, final_fit, agree.share, screened_agreements,
                                         s_.record_flag_features ? &res.diagnostics : nullptr);
    res.stages.push_back({"flag", us_since(t0)});
    res.agreement = agree.share;
    return res;
  }

  // Whether the confident flag's failure score (GeometricSettings::flag_bias and the flag_w_ weights) is below 0.
  // cloud_ground_y: ground_height_y of the cloud; `share`: the final pose's agreement (> 0); `screened`: every
  // screened start's pose and agreement. With `features`, every term is computed and appended to it
  // (GeometricSettings::record_flag_features).
  bool score_says_confident(const data::RegistrationInput& in, double cloud_ground_y, const IcpResult& fit, double share,
                            const std::vector<std::pair<geometry::Pose, double>>& screened,
                            std::vector<std::pair<std::string, double>>* features = nullptr) const {
    // A near tie: the best distinct pose among the screened starts (at the screening's 2000 points).
    double rival = 0;
    for (const auto& [T, a] : screened) {
      const auto e = geometry::pose_error(T, fit.T_cam_cloud);
      if (e.rte_m >= 2.0 || e.rre_geodesic_deg >= 4.0) rival = std::max(rival, a);
    }
    // The agreement's peak: the pose turned about the camera's y axis and slid along its optical axis, with the
    // same scale field (no refinement). Each term w x / share has x in [0, 1]; where the terms not yet computed
    // cannot move the score across 0, they are skipped (the flag is the same, ~2 ms less).
    const double log_yaw_vif = std::log(std::max(1.0, fit.yaw_vif));
    const double known = s_.flag_bias + s_.flag_w_agreement * share + s_.flag_w_rival * rival / share +
                         s_.flag_w_fitness * fit.fitness + s_.flag_w_log_yaw_vif * log_yaw_vif;
    auto lo = [&](double w) { return std::min(0.0, w / share); };
    auto hi = [&](double w) { return std::max(0.0, w / share); };
    auto decided = [&](double partial, std::initializer_list<double> left) {
      double l = partial, h = partial;
      for (double w : left) l += lo(w), h += hi(w);
      return h < -1e-9 || l > 1e-9;
    };
    auto agreement_at = [&](const geometry::Pose& T) { return agreement(in, cloud_ground_y, IcpResult{T, fit.log_scale}, 4000).share; };
    // The higher agreement of each pair: turned by -+flag_turn_deg, slid by -+flag_slide_m.
    auto best_turned = [&] {
      double best = 0;
      for (double sign : {-1.0, 1.0}) best = std::max(best, agreement_at(turned_about_camera(fit.T_cam_cloud, sign * s_.flag_turn_deg)));
      return best;
    };
    auto best_slid = [&] {
      double best = 0;
      for (double sign : {-1.0, 1.0}) best = std::max(best, agreement_at(slid_along_axis(fit.T_cam_cloud, sign * s_.flag_slide_m)));
      return best;
    };
    if (features) {
      const double turned = best_turned(), slid = best_slid();
      features->insert(features->end(), {{"flag_agreement", share}, {"flag_turned", turned}, {"flag_slid", slid},
                                         {"flag_rival", rival}, {"flag_fitness", fit.fitness}, {"flag_log_yaw_vif", log_yaw_vif}});
      return known + s_.flag_w_turned * turned / share + s_.flag_w_slid * slid / share < 0;
    }
    if (decided(known, {s_.flag_w_turned, s_.flag_w_slid})) return known + lo(s_.flag_w_turned) + lo(s_.flag_w_slid) < 0;
    const double turned = s_.flag_w_turned != 0 ? best_turned() : 0.0;
    const double with_turned = known + s_.flag_w_turned * turned / share;
    if (decided(with_turned, {s_.flag_w_slid})) return with_turned + lo(s_.flag_w_slid) < 0;
    const double slid = s_.flag_w_slid != 0 ? best_slid() : 0.0;
    return with_turned + s_.flag_w_slid * slid / share < 0;
  }

  // The prior's agreement with a refined pose, its depths corrected by the estimated global scale and, with
  // agreement_uses_field, by the smooth scale field too. cloud_ground_y: ground_height_y of the input's cloud.
  PriorAgreement agreement(const data::RegistrationInput& in, double cloud_ground_y, const IcpResult& fit, int max_points) const {
    if (fit.log_scale.size() == 0) return prior_agreement(in, fit.T_cam_cloud, max_points, 1.0, cloud_ground_y);
    if (!s_.agreement_uses_field || fit.log_scale.size() == 1)
      return prior_agreement(in, fit.T_cam_cloud, max_points, std::exp(fit.log_scale[0]), cloud_ground_y);
    const ScaleGrid grid(s_.scale_grid_cols, s_.scale_grid_rows, in.camera.width, in.camera.height);
    if (fit.log_scale.size() != 1 + grid.nodes())
      return prior_agreement(in, fit.T_cam_cloud, max_points, std::exp(fit.log_scale[0]), cloud_ground_y);
    return prior_agreement(
        in, fit.T_cam_cloud, max_points, [&](int col, int row) { return std::exp(field_log_scale(fit.log_scale, grid.taps(col, row))); },
        cloud_ground_y);
  }

  std::vector<Hypothesis> global_search(const BevGrid& grid, const std::vector<Eigen::Vector2f>& cloud_xz,
                                        const std::vector<float>& cloud_w, const std::vector<Eigen::Vector2f>& surf_xz,
                                        const std::vector<float>& surf_w, int count) const {
    // Correlating blur(map) with blur(template) equals correlating the map blurred by sqrt(2) sigma with the
    // raw template (Gaussians compose), so only the map is blurred, once.
    const cv::Mat map = grid.raster(cloud_xz, cloud_w, std::sqrt(2.0) * s_.bev_blur_cells, s_.bev_highpass_cells);
    cv::Mat map_f;
    cv::dft(map, map_f, 0);
    const int n = grid.size();
    const int window = static_cast<int>(std::ceil(s_.search_radius_m / grid.cell()));
    const int bins = static_cast<int>(std::lround(360.0 / s_.yaw_step_deg));
    std::vector<Hypothesis> per_bin(static_cast<size_t>(bins)), per_bin_second(static_cast<size_t>(bins));
    std::vector<Eigen::Vector2f> rotated(surf_xz.size());
    cv::Mat tmpl_f, prod, corr;
    // The two strongest translations of bin b's correlation (at least 4 m apart: repetitive streets have
    // several); at(dr, dc) reads its value at the camera's cell offset (dr, dc).
    auto peaks_of_bin = [&](int b, double yaw, auto at) {
      Hypothesis first, second;
      first.score = second.score = -1;
      first.yaw = second.yaw = yaw;
      for (int dr = -window; dr <= window; ++dr)
        for (int dc = -window; dc <= window; ++dc) {
          if (dr * dr + dc * dc > window * window) continue;
          const float v = at(dr, dc);
          const Eigen::Vector2d u(dc * grid.cell(), dr * grid.cell());
          if (v > first.score) {
            if ((u - first.u).norm() >= 4.0) second = first;
            first.score = v;
            first.u = u;
          } else if (v > second.score && (u - first.u).norm() >= 4.0) {
            second.score = v;
            second.u = u;
          }
        }
      per_bin[static_cast<size_t>(b)] = first;
      per_bin_second[static_cast<size_t>(b)] = second;
    };
    // With an even number of bins, bin b + bins/2 is bin b turned by 180 deg: its rotated points are exactly the
    // negated ones, whose raster is t'(c) = t(-1 - c) (cells are floor(x / cell)), so its correlation is
    // IDFT(M T)(u - (1, 1)) instead of IDFT(M conj(T))(u): one template and one forward DFT serve both bins.
    const bool paired = bins % 2 == 0;
    for (int b = 0; b < (paired ? bins / 2 : bins); ++b) {
      const double yaw = -M_PI + (b + 0.5) * 2 * M_PI / bins;
      const float c = static_cast<float>(std::cos(yaw)), sn = static_cast<float>(std::sin(yaw));
      // R^T X for R = R_y(yaw): x' = c x - s z, z' = s x + c z.
      for (size_t i = 0; i < surf_xz.size(); ++i)
        rotated[i] = {c * surf_xz[i].x() - sn * surf_xz[i].y(), sn * surf_xz[i].x() + c * surf_xz[i].y()};
      const cv::Mat tmpl = grid.raster(rotated, surf_w, 0.0, 0.0);
      cv::dft(tmpl, tmpl_f, 0);
      cv::mulSpectrums(map_f, tmpl_f, prod, 0, true);
      cv::idft(prod, corr, cv::DFT_REAL_OUTPUT | cv::DFT_SCALE);
      // corr(u) = sum_c map(c + u) tmpl(c): u is the camera's cell offset in the cloud frame (wrapped).
      peaks_of_bin(b, yaw, [&](int dr, int dc) { return corr.at<float>((dr + n) % n, (dc + n) % n); });
      if (paired) {
        cv::mulSpectrums(map_f, tmpl_f, prod, 0, false);
        cv::idft(prod, corr, cv::DFT_REAL_OUTPUT | cv::DFT_SCALE);
        peaks_of_bin(b + bins / 2, -M_PI + (b + bins / 2 + 0.5) * 2 * M_PI / bins,
                     [&](int dr, int dc) { return corr.at<float>((dr - 1 + 2 * n) % n, (dc - 1 + 2 * n) % n); });
      }
    }
    // Non-maximum suppression in heading and translation jointly: a peak is dropped only when a stronger one
    // lies within 2.5 heading bins *and* 4 m of it. (Suppressing over heading alone lost the true peak on
    // straight roads, where a wrong translation 6-10 degrees off scores higher: KITTI frame 000001, 16 -> 41
    // of 50 right.)
    std::vector<Hypothesis> all = per_bin;
    for (const auto& h : per_bin_second)
      if (h.score > 0) all.push_back(h);
    std::sort(all.begin(), all.end(), [](const auto& a, const auto& b) { return a.score > b.score; });
    const double yaw_window = 2.5 * 2 * M_PI / bins;
    std::vector<Hypothesis> peaks;
    for (const auto& h : all) {
      if (static_cast<int>(peaks.size()) >= count) break;
      bool suppressed = false;
      for (const auto& p : peaks)
        if (std::abs(std::remainder(h.yaw - p.yaw, 2 * M_PI)) < yaw_window && (h.u - p.u).norm() < 4.0) suppressed = true;
      if (!suppressed) peaks.push_back(h);
    }
    return peaks;
  }

  GeometricSettings s_;
};

}  // namespace

std::unique_ptr<Engine> make_geometric_engine(const GeometricSettings& settings) {
  return std::make_unique<GeometricEngine>(settings);
}

}  // namespace i2p::engines
