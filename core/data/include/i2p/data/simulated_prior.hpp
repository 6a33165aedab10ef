// A stand-in for UniDepthV2 where no real prior exists (shared/guide/unidepth.md): a true depth map is
// degraded the way a monocular metric network errs, and an uncertainty map honestly correlated with the
// injected error is produced, then normalised with the same Norm as a real UniDepthV2 map.
//
// Error model, in log depth (pred = true * exp(e)), e = g + l(u,v) + n(u,v) + b(u,v), then edge smearing:
//   g       per-image global scale error ~ N(0, global_scale_log_std)
//   l       smooth low-frequency field (a few random 2D cosines of 0.3..2 cycles per image), std
//   lowfreq_log_std n       spatially correlated noise, std noise_log_std_base + noise_log_std_per_m * depth
//   b       a few elliptic "blunder" blobs (glass, reflections, thin structures) biased by +-blob_log_bias
//   edges   within edge_band_px of a depth discontinuity, depth is blurred across the edge (mixed fg/bg)
//   unknown pixels without true depth (sky, above the LiDAR) get an extrapolated depth and high uncertainty
// Uncertainty ~ (|l| + sigma_n + |b| + edge and unknown terms) * lognormal jitter: it knows the local error
// (as UniDepthV2's scale-invariant loss teaches it) but not the global scale g.
#pragma once

#include <cstdint>
#include <string>

#include "i2p/common/result.hpp"
#include "i2p/data/depth_prior.hpp"
#include "i2p/data/point_cloud.hpp"
#include "i2p/geometry/camera.hpp"

namespace i2p::data {

enum class PriorLevel { kDefault, kPoor };
Result<PriorLevel> parse_prior_level(const std::string& name);  // "default" | "poor"

struct SimulatedPriorSettings {
  double global_scale_log_std = 0.05;  // per-image scale error (std of log scale)
  double lowfreq_log_std = 0.03;
  double noise_log_std_base = 0.012;
  double noise_log_std_per_m = 0.0003;  // noise grows with depth (up to 80 m)
  double noise_correlation_px = 2.0;    // Gaussian correlation length of n
  int blob_count = 3;
  double blob_log_bias = 0.15;
  double edge_band_px = 2.0;
  double edge_log_jump = 0.15;    // |log d - log d_neighbour| that counts as a discontinuity
  double unknown_log_std = 0.25;  // extra error where no true depth exists
  double uncertainty_jitter_log_std = 0.35;

  // The default level is tuned so that AbsRel against the true depth is 0.05..0.07 (UniDepthV2 on KITTI);
  // `poor` doubles every error term (and so the AbsRel).
  static SimulatedPriorSettings for_level(PriorLevel level);
};

struct SimulatedPrior {
  DepthPrior prior;   // depth everywhere (> 0) and the normalised confidence, simulated = true
  GridF uncertainty;  // the UniDepthV2-style map it was normalised from (larger = worse, in [3.4e-4, 2981])
};

// From a dense true depth (0 = no surface, e.g. sky).
SimulatedPrior simulate_prior(const GridF& true_depth_m, const SimulatedPriorSettings& settings,
                              std::uint64_t seed);

// LiDAR points (camera frame) z-buffered into a sparse depth image of the camera's size (0 = no point).
GridF sparse_lidar_depth(const PointCloud& cloud_cam, const geometry::PinholeCamera& camera);
// Median gap (px) between consecutive measured pixels of a sparse depth image along its columns (vertical:
// the spacing of the scan's rows) or rows; 0 when fewer than 50 gaps exist.
int median_gap_px(const GridF& sparse_depth_m, bool vertical);
// Scans whose rows lie more than this far apart along a column are first interpolated along rows and columns
// (a 32-beam LiDAR in a 1600x900 camera); KITTI's 64 beams in its 1242x375 camera (10 px along a column,
// where neighbouring beams fall into alternate columns) are not.
inline constexpr int kSparseRowGapPx = 16;
// Dense depth from a sparse one: for sparse scans (above) first linear interpolation in inverse depth between
// neighbouring returns of one surface along rows, then columns (exact on planes), then nearest-preferring
// morphological filling (in the spirit of Ku et al., "In Defense of Classical Image Processing", 2018).
// Pixels above the top LiDAR return of their column stay 0.
GridF densify_depth(const GridF& sparse_depth_m);
// The KITTI stand-in: densify the LiDAR, then simulate_prior on it.
SimulatedPrior simulate_prior_from_lidar(const PointCloud& cloud_cam, const geometry::PinholeCamera& camera,
                                         const SimulatedPriorSettings& settings, std::uint64_t seed);

// AbsRel = mean |pred - true| / true over pixels where both are > 0.
double abs_rel(const GridF& pred_m, const GridF& true_m);

}  // namespace i2p::data
