// A monocular metric depth prior for one image: z-depth in metres and a confidence in [0, 1]
// (larger = more reliable, the paper's C-bar = Norm(C), Sec. III-B), both at the image's size.
// depth_m == 0 marks "no prediction"; such pixels always have confidence 0.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>

#include "i2p/common/result.hpp"
#include "i2p/data/grid.hpp"
#include "i2p/data/npy.hpp"

namespace i2p::data {

struct DepthPrior {
  GridF depth_m;
  GridF confidence;        // in [0, 1], larger = more reliable
  bool simulated = false;  // true when made by simulate_prior (reported results must say so)

  int width() const { return depth_m.width; }
  int height() const { return depth_m.height; }
  bool empty() const { return depth_m.empty(); }
};

// A depth prior shared read-only: copies share one map, so the server's cache hands the same prior to every
// request that names it without copying 2 x W x H floats. Empty by default. To change a map, copy *it, change
// the copy and assign it back.
class SharedDepthPrior {
 public:
  SharedDepthPrior() = default;
  SharedDepthPrior(DepthPrior prior)  // NOLINT(google-explicit-constructor): `in.prior = prior` reads well
      : p_(std::make_shared<const DepthPrior>(std::move(prior))) {}
  explicit SharedDepthPrior(std::shared_ptr<const DepthPrior> prior) : p_(std::move(prior)) {}

  const DepthPrior& get() const { return p_ ? *p_ : empty_prior(); }
  const DepthPrior& operator*() const { return get(); }
  const DepthPrior* operator->() const { return &get(); }
  int width() const { return get().width(); }
  int height() const { return get().height(); }
  bool empty() const { return get().empty(); }

 private:
  static const DepthPrior& empty_prior() {
    static const DepthPrior none;
    return none;
  }
  std::shared_ptr<const DepthPrior> p_;
};

// What a confidence map handed in means. Told apart by this explicit field, never guessed from the values.
enum class ConfidenceKind {
  kUniDepthUncertainty,   // UniDepthV2's `confidence` output: exp(log-error), about [3.4e-4, 2981], larger =
                          // WORSE
  kNormalizedConfidence,  // already in [0, 1], larger = better
};
Result<ConfidenceKind> parse_confidence_kind(const std::string& name);  // "uncertainty" | "confidence"

// Norm of the paper (Sec. III-B) for a UniDepthV2 uncertainty map U, per image:
//   l = log(U) over pixels with valid depth; l05, l95 = its 5th and 95th percentiles;
//   C-bar = clip((l95 - l) / (l95 - l05), 0, 1)     (so l <= l05 -> 1, l >= l95 -> 0).
// When l95 - l05 < 1e-6 (a constant map) every valid pixel gets 1. Pixels with invalid depth get 0.
GridF normalize_uncertainty(const GridF& uncertainty, const GridF& depth_m);

// A usable depth prediction is in (0, kMaxPriorDepthM] metres; a map needs at least kMinPriorUsableFraction
// of its pixels usable, and not all at one depth, to say anything about the scene.
inline constexpr double kMaxPriorDepthM = 1000.0;
inline constexpr double kMinPriorUsableFraction = 0.05;

// Builds a prior from raw maps. Checks: same size, finite non-negative depth, positive finite uncertainty
// or a normalised confidence within [0, 1], enough usable pixels (above) that do not all hold one depth.
// `what` prefixes error messages (e.g. "depth_prior").
Result<DepthPrior> make_depth_prior(GridF depth_m, GridF confidence_raw, ConfidenceKind kind,
                                    const std::string& what);

// A 2D map from a .npy array of shape (H, W), (1, H, W) or (1, 1, H, W).
Result<GridF> grid_from_npy(const NpyArray& array, const std::string& what);
// UniDepthV2 outputs saved with np.save: depth (metres) and confidence (of the stated kind).
Result<DepthPrior> load_depth_prior_npy(const std::filesystem::path& depth_npy,
                                        const std::filesystem::path& confidence_npy, ConfidenceKind kind);
// KITTI's depth convention: 16-bit PNG holding depth * 256, 0 = no depth. Without a confidence map every
// pixel with depth gets confidence 1.
Result<GridF> read_kitti_depth_png(const std::filesystem::path& path);

// Resampling exactly like the image (see protocol.hpp): nearest neighbour with pixel-centre alignment, so no
// depth is invented across edges.
DepthPrior resize_prior(const DepthPrior& prior, int width, int height);
DepthPrior crop_prior(const DepthPrior& prior, int x0, int y0, int width, int height);
GridF resize_nearest(const GridF& grid, int width, int height);
GridF crop_grid(const GridF& grid, int x0, int y0, int width, int height);

}  // namespace i2p::data
