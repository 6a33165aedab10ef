#include "surface.hpp"

#include <cmath>

#include "i2p/engines/surface_lifting.hpp"

namespace i2p::engines::geometric {

Surface lift(const data::RegistrationInput& in, const GeometricSettings& s) {
  LiftedSurface l = lift_surface(in, {s.lift_stride_px, s.min_confidence, s.min_depth_m, s.max_depth_m,
                                      s.lift_smooth_px, s.lift_smooth_log, s.lift_smooth_above_noise});
  if (s.scanner_top_margin_deg >= 0 && in.scanner_origin_cam_m && in.scanner_top_elevation_deg)
    keep_seen_by_scanner(l.points, l.weights, *in.scanner_origin_cam_m,
                         *in.scanner_top_elevation_deg + s.scanner_top_margin_deg);
  Surface surf{std::move(l.points), std::move(l.weights), {}, {}, 0, l.pixel_noise_log, l.smoothed};
  if (s.smooth_scale) {
    const ScaleGrid grid(s.scale_grid_cols, s.scale_grid_rows, in.camera.width, in.camera.height);
    surf.field_nodes = grid.nodes();
    surf.taps.resize(static_cast<size_t>(surf.points.cols()));
    for (Eigen::Index i = 0; i < surf.points.cols(); ++i) {
      const Eigen::Vector2d uv = in.camera.project_unbounded(surf.points.col(i).cast<double>());
      surf.taps[static_cast<size_t>(i)] = grid.taps(uv.x(), uv.y());
    }
  }
  return surf;
}

void keep_seen_by_scanner(Eigen::Matrix3Xf& points, Eigen::VectorXf& weights,
                          const Eigen::Vector3d& origin_cam_m, double max_elevation_deg) {
  const double tan_max = std::tan(max_elevation_deg * M_PI / 180.0);
  Eigen::Index kept = 0;
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    if (above_elevation(points.col(i).cast<double>(), origin_cam_m, tan_max)) continue;
    points.col(kept) = points.col(i);
    weights[kept] = weights[i];
    ++kept;
  }
  points.conservativeResize(3, kept);
  weights.conservativeResize(kept);
}

void mark_structure(Surface& surf, double ground_y, double band_low_m) {
  surf.structure.resize(static_cast<size_t>(surf.points.cols()));
  for (Eigen::Index i = 0; i < surf.points.cols(); ++i)
    surf.structure[static_cast<size_t>(i)] = ground_y - surf.points(1, i) >= band_low_m;
}

}  // namespace i2p::engines::geometric
