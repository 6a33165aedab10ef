// The geometric engine's first stage (private to the engine): the depth prior lifted to surface points in the
// camera frame (surface_lifting.hpp), with each point's scale-field taps.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <vector>

#include "i2p/data/protocol.hpp"
#include "i2p/engines/geometric_engine.hpp"
#include "scale_field.hpp"

namespace i2p::engines::geometric {

// Lifted surface points with their weights and a structure mask.
struct Surface {
  Eigen::Matrix3Xf points;  // camera frame, m
  Eigen::VectorXf weights;
  std::vector<char> structure;  // above the ground by band_low_m or more (set once the ground is known)
  std::vector<FieldTaps> taps;  // each point's scale-field nodes (from its pixel); empty without smooth_scale
  int field_nodes = 0;          // 0 without smooth_scale
  double pixel_noise_log = 0;   // LiftedSurface::pixel_noise_log of the prior
  bool smoothed = false;        // whether the lifting smoothed the prior (above lift_smooth_above_noise)
};

// The prior lifted (lift_surface), without the points the scanner could not have seen where the input says
// where it was and how high it reached (GeometricSettings::scanner_top_margin_deg), with the field's taps.
Surface lift(const data::RegistrationInput& in, const GeometricSettings& s);

// Whether camera-frame point p_cam lies above the elevation whose tangent is tan_max_elevation, seen from
// origin_cam_m above the camera's horizontal plane (y down): atan2(-y, |(x, z)|) > max, without the arc
// tangent.
inline bool above_elevation(const Eigen::Vector3d& p_cam, const Eigen::Vector3d& origin_cam_m,
                            double tan_max_elevation) {
  const Eigen::Vector3d v = p_cam - origin_cam_m;
  return -v.y() > tan_max_elevation * std::hypot(v.x(), v.z());
}

// Keeps the camera-frame points (and their weights) whose elevation seen from origin_cam_m, above the
// camera's horizontal plane (y down), is at most max_elevation_deg. A surface point above the scanner's
// highest beam has no LiDAR return to match: on a crown or a lamp head the refinement would pair it with the
// lower part that the scanner did reach, and the pose would move to bring the two together.
void keep_seen_by_scanner(Eigen::Matrix3Xf& points, Eigen::VectorXf& weights,
                          const Eigen::Vector3d& origin_cam_m, double max_elevation_deg);

// Marks the points at least band_low_m above the surface's ground (y down: ground_y - y).
void mark_structure(Surface& surf, double ground_y, double band_low_m);

// log k of surface point i for log_scale = [] (k = 1), [s_0] or [s_0, s_1..s_M].
inline double log_scale_of(const Surface& surf, const Eigen::VectorXd& log_scale, Eigen::Index i) {
  if (log_scale.size() == 0) return 0.0;
  if (surf.field_nodes > 0 && log_scale.size() == 1 + surf.field_nodes)
    return field_log_scale(log_scale, surf.taps[static_cast<size_t>(i)]);
  return log_scale[0];
}

}  // namespace i2p::engines::geometric
