// The bird's-eye-view search of the geometric engine (its global stage): the heading and ground-plane
// translation that best overlay two sets of (x, z) positions in a gravity-aligned frame (y down), by FFT
// correlation of their occupancy rasters for every heading bin. OpenCV's DFT; no engine types.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <vector>

namespace i2p::solvers {

// Bird's-eye-view raster of weighted (x, z) positions: occupancy 1 - exp(-weight sum / 3) per cell.
class BevGrid {
 public:
  // size x size cells of `cell` m, centred on the origin.
  BevGrid(int size, double cell) : size_(size), cell_(cell) {}
  // Occupancy of weighted (x, z) positions, blurred by `blur` cells and band-passed at `highpass` cells (0:
  // off).
  cv::Mat raster(const std::vector<Eigen::Vector2f>& xz, const std::vector<float>& w, double blur,
                 double highpass) const;
  int size() const { return size_; }
  double cell() const { return cell_; }

 private:
  int size_;
  double cell_;
};

// No defaults here: the caller's settings hold them (GeometricSettings for the geometric engine).
struct BevSearchSettings {
  int size = 0;               // raster cells per side
  double cell_m = 0;          // raster cell (m)
  double yaw_step_deg = 0;    // heading bins of 360 / yaw_step_deg
  double radius_m = 0;        // |translation| searched on the ground plane (m)
  double blur_cells = 0;      // Gaussian blur of both rasters (cells)
  double highpass_cells = 0;  // the reference raster minus its blur at this scale (0: off)
};

// One peak of the correlation: the template's heading and the offset that place it on the reference.
struct BevPeak {
  double yaw = 0;  // rotation about y (rad) taking the template into the reference
  Eigen::Vector2d u = Eigen::Vector2d::Zero();  // the template origin's (x, z) position in the reference (m)
  double score = 0;                             // correlation (occupancy overlap)
};

// The `count` strongest peaks, strongest first, after non-maximum suppression in heading and translation
// jointly. reference_xz / template_xz: positions with their weights.
std::vector<BevPeak> bev_search(const std::vector<Eigen::Vector2f>& reference_xz,
                                const std::vector<float>& reference_w,
                                const std::vector<Eigen::Vector2f>& template_xz,
                                const std::vector<float>& template_w, const BevSearchSettings& s, int count);

// The search repeated with the template's positions multiplied by each of `scales` (about its origin: a
// monocular prior whose metric scale is off by a few per cent draws a road's edges too wide or too narrow,
// and the overlay that fits them best may be turned): every scale's `count` peaks pooled, strongest first; a
// peak in the heading bin of a stronger one and within one cell of it is dropped. At most `count` peaks.
std::vector<BevPeak> bev_search_scaled(const std::vector<Eigen::Vector2f>& reference_xz,
                                       const std::vector<float>& reference_w,
                                       const std::vector<Eigen::Vector2f>& template_xz,
                                       const std::vector<float>& template_w, const BevSearchSettings& s,
                                       const std::vector<double>& scales, int count);

}  // namespace i2p::solvers
