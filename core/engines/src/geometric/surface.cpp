#include "surface.hpp"

#include "i2p/engines/surface_lifting.hpp"

namespace i2p::engines::geometric {

Surface lift(const data::RegistrationInput& in, const GeometricSettings& s) {
  LiftedSurface l = lift_surface(in, {s.lift_stride_px, s.min_confidence, s.min_depth_m, s.max_depth_m,
                                      s.lift_smooth_px, s.lift_smooth_log, s.lift_smooth_above_noise});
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

void mark_structure(Surface& surf, double ground_y, double band_low_m) {
  surf.structure.resize(static_cast<size_t>(surf.points.cols()));
  for (Eigen::Index i = 0; i < surf.points.cols(); ++i)
    surf.structure[static_cast<size_t>(i)] = ground_y - surf.points(1, i) >= band_low_m;
}

}  // namespace i2p::engines::geometric
