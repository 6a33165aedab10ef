// The scene's own ambiguity along the camera's optical axis (private to the engine): whether the LiDAR cloud,
// moved along the axis, lies on itself, so that no prior, however good, could tell where along it the camera
// is (a corridor with nothing along it). A property of the scan and of the pose's axis, not of the prior.
#pragma once

#include "i2p/data/protocol.hpp"
#include "i2p/engines/geometric_engine.hpp"
#include "i2p/geometry/pose.hpp"
#include "i2p/solvers/point_index.hpp"
#include "scaled_icp.hpp"

namespace i2p::engines::geometric {

// The diagnostic that carries axis_self_similarity's share (counted in full) with record_flag_features.
inline constexpr const char* kDiagnosticAxisSelfSimilarity = "axis_self_similarity";

// The cloud's structure points (band_low_m above cloud_ground_y or more) in the camera's view (depth 3 m to
// max_depth_m, the prior's lifted range; inside the image), at most self_similar_points of them spread
// evenly, each moved by every slide of the axis check (axis_check_min_m / step_m / range_m) along the
// camera's optical axis in the cloud frame. A moved point lies on the cloud where its distance to the nearest
// cloud point's plane (point-to-point where that point has no normal) is within self_similar_tolerance_m x
// max(1, depth / 10 m). Returns the largest share over the slides of points that lie on the cloud: 1 where
// the scene is the same all along the axis; 0 where no point is tested. A slide stops counting once its share
// can no longer reach stop_below, so a result below stop_below is only a bound, and the result reaches
// stop_below exactly where the share counted in full does (0: every slide counted in full).
double axis_self_similarity(const data::RegistrationInput& in, double cloud_ground_y,
                            const geometry::Pose& T_cam_cloud, const solvers::PointIndex& cloud,
                            NormalCache& normals, const GeometricSettings& s, double stop_below);

}  // namespace i2p::engines::geometric
