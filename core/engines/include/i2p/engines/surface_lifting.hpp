// The paper's RMDE surface points (Sec. III-B): the depth prior lifts reliable pixels to camera-frame points
// p = D(u, v) * [r_x, r_y, 1]. Shared by the engines that align the lifted surface to the cloud.
#pragma once

#include <Eigen/Core>

#include "i2p/data/protocol.hpp"

namespace i2p::engines {

struct LiftSettings {
  int stride_px = 2;            // one point per stride_px pixels in each direction
  float min_confidence = 0.3f;  // C-bar threshold (skips sky and unreliable pixels)
  float min_depth_m = 1.0f, max_depth_m = 50.0f;
  // Edge-preserving smoothing of the prior on the lifted grid, where the prior's pixel noise (pixel_noise_log
  // below) exceeds smooth_above_noise (smooth_px 0: never; smooth_above_noise 0: always). A
  // confidence-weighted joint bilateral filter: inverse depth (affine in the pixel on any plane, so a plane
  // stays a plane) averaged with a spatial std of smooth_px image pixels and a range std of smooth_log in log
  // depth (depth edges keep). Why: a lifted point's depth error lies along its ray, so pixel noise scatters
  // the surface in depth, and nearest-neighbour association then matches a closed object's too-near points to
  // its front face and its too-far ones to its sides or nothing: the fit slides forward (BENCHMARK.md, "Why
  // the geometric engine's defaults", lift_smooth_*).
  double smooth_px = 0.0, smooth_log = 0.2, smooth_above_noise = 0.0;
};

struct LiftedSurface {
  Eigen::Matrix3Xf points;  // camera frame, metres (metric up to the prior's errors)
  Eigen::VectorXf weights;  // the prior's confidence of each point
  // The prior's pixel noise in log depth: 1.4826 x the median over lifted pixels of |log D - the mean of its
  // four grid neighbours' log D| (a robust std of the high-frequency part; 0 when there are too few pixels).
  // The levels of the simulated and KITTI priors are on the benchmark page (BENCHMARK.md, lift_smooth_*).
  double pixel_noise_log = 0.0;
  bool smoothed = false;  // whether LiftSettings' smoothing ran
};

// Precondition: the prior has the image's size.
LiftedSurface lift_surface(const data::RegistrationInput& input, const LiftSettings& settings);

// The ground's y in a gravity-aligned frame whose y axis points down (the camera's): the mode of y, in 5 cm
// bins, over points 0.5..4 m below the origin; 1.65 m (KITTI's camera height) when there are none.
double ground_height_y(const Eigen::Matrix3Xf& points);

}  // namespace i2p::engines
