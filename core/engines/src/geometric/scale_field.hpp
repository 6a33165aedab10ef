// The geometric engine's unknowns and their normal equations (private to the engine).
//
// Unknowns of the refinement: the left perturbation [w, v] of T_cam_cloud (6), the prior's global log scale
// s_0 (1) and, with smooth_scale, a field of log-scale offsets on a scale_grid_cols x scale_grid_rows grid of
// nodes over the image, interpolated bilinearly: log k(u, v) = s_0 + sum_j b_j(u, v) s_j. The global term is
// the prior's per-image scale error; the field absorbs its smooth low-frequency error, which otherwise bends
// the lifted surface and biases the pose (BENCHMARK.md, "geometric engine").
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <utility>
#include <vector>

#include "i2p/geometry/camera.hpp"

namespace i2p::engines::geometric {

constexpr int kPoseParams = 6;
constexpr int kGlobalScale = 6;  // index of s_0

// The (at most 4) field nodes a pixel depends on and their bilinear weights.
struct FieldTaps {
  std::array<int, 4> node{-1, -1, -1, -1};
  std::array<double, 4> weight{0, 0, 0, 0};
};

// The scale field's layout: cols x rows nodes (at least 2 x 2) spread over an image of width_px x height_px.
class ScaleGrid {
 public:
  ScaleGrid(int cols, int rows, int width_px, int height_px)
      : cols_(std::max(cols, 2)), rows_(std::max(rows, 2)) {
    du_ = std::max(1.0, static_cast<double>(width_px - 1)) / (cols_ - 1);
    dv_ = std::max(1.0, static_cast<double>(height_px - 1)) / (rows_ - 1);
  }
  int nodes() const { return cols_ * rows_; }
  // The taps of pixel (u, v) (px), clamped onto the grid.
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

// log k = s_0 + sum_j b_j s_j at a pixel with field taps t (log_scale = [s_0, s_1..s_M]).
inline double field_log_scale(const Eigen::VectorXd& log_scale, const FieldTaps& t) {
  double v = log_scale[0];
  for (int q = 0; q < 4; ++q) v += t.weight[q] * log_scale[1 + t.node[q]];
  return v;
}

// The pixel of a camera-frame point p (z > 0) and its Jacobians: du_dp (2x3) and dp_dxi = [-[p]x | I] (3x6),
// for the left perturbation [w, v] of T_cam_cloud.
struct PixelJacobians {
  Eigen::Matrix<double, 2, 3> du_dp;
  Eigen::Matrix<double, 3, 6> dp_dxi;
};
inline PixelJacobians pixel_jacobians(const geometry::PinholeCamera& cam, const Eigen::Vector3d& p) {
  PixelJacobians j;
  j.du_dp << cam.fx / p.z(), 0, -cam.fx * p.x() / (p.z() * p.z()), 0, cam.fy / p.z(),
      -cam.fy * p.y() / (p.z() * p.z());
  j.dp_dxi << 0, p.z(), -p.y(), 1, 0, 0, -p.z(), 0, p.x(), 0, 1, 0, p.y(), -p.x(), 0, 0, 0, 1;
  return j;
}

// Adds one residual r with weight w to the normal equations H dx = -g: pose Jacobian J (the first 6 unknowns)
// and, where the refinement estimates the scale (scale_terms > 0), d r / d s_0 = ds0 and d r / d s_j = ds0
// b_j at the field's taps (null: s_0 only). Only the pose-scale block above the diagonal is filled; the
// caller mirrors it before solving.
inline void add_residual(Eigen::MatrixXd& H, Eigen::VectorXd& g, const Eigen::Matrix<double, 6, 1>& J,
                         double r, double w, int scale_terms, double ds0, const FieldTaps* taps) {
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

}  // namespace i2p::engines::geometric
