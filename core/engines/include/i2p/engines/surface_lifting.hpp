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
};

struct LiftedSurface {
  Eigen::Matrix3Xf points;  // camera frame, metres (metric up to the prior's errors)
  Eigen::VectorXf weights;  // the prior's confidence of each point
};

// Precondition: the prior has the image's size.
LiftedSurface lift_surface(const data::RegistrationInput& input, const LiftSettings& settings);

// The ground's y in a gravity-aligned frame whose y axis points down (the camera's): the mode of y, in 5 cm
// bins, over points 0.5..4 m below the origin; 1.65 m (KITTI's camera height) when there are none.
double ground_height_y(const Eigen::Matrix3Xf& points);

}  // namespace i2p::engines
