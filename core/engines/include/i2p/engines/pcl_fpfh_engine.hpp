// The comparison anchor ("pcl-fpfh"): what a user would otherwise assemble from PCL on the same lifted
// surface and cloud: voxel grid, normals, FPFH features (Rusu et al., ICRA 2009), sample-consensus
// pre-rejective alignment (Buch et al., ICRA 2013), then generalised ICP (Segal et al., RSS 2009). Rigid (no
// scale). The ground is removed first, as a PCL user would, since FPFH cannot tell one patch of it from
// another.
#pragma once

#include <memory>

#include "i2p/engines/engine.hpp"
#include "i2p/engines/surface_lifting.hpp"

namespace i2p::engines {

struct PclFpfhSettings {
  LiftSettings lift;
  double cloud_radius_m = 70.0;  // LiDAR points farther from the cloud's origin cannot be in view
  double min_height_m = 0.25;    // ground removal: keep points this far above the ground (mode of y)
  double voxel_m = 0.5;          // both clouds
  double normal_radius_m = 1.5;
  double feature_radius_m = 4.0;  // FPFH support (8 voxels)
  int ransac_iterations = 20000;
  int correspondence_randomness = 10;  // k nearest features to draw from
  float similarity_threshold = 0.85f;  // polygonal edge-length pre-rejection
  double max_correspondence_m = 1.5;   // inlier distance of the consensus
  float inlier_fraction = 0.15f;       // of the source, for a hypothesis to be accepted
  int gicp_iterations = 30;
  double gicp_max_correspondence_m = 1.0;
  double min_confident_inliers = 0.3;  // consensus inlier share for `confident`
};

std::unique_ptr<Engine> make_pcl_fpfh_engine(const PclFpfhSettings& settings = {});

}  // namespace i2p::engines
