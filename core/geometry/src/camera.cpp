#include "i2p/geometry/camera.hpp"

#include <algorithm>
#include <cmath>

namespace i2p::geometry {

Eigen::Matrix3d PinholeCamera::K() const {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  K(0, 0) = fx;
  K(1, 1) = fy;
  K(0, 2) = cx;
  K(1, 2) = cy;
  return K;
}

PinholeCamera PinholeCamera::from_K(const Eigen::Matrix3d& K, int w, int h) {
  return {K(0, 0), K(1, 1), K(0, 2), K(1, 2), w, h};
}

bool PinholeCamera::valid() const {
  return std::isfinite(fx) && std::isfinite(fy) && std::isfinite(cx) && std::isfinite(cy) && fx > 0 &&
         fy > 0 && width > 0 && height > 0;
}

PinholeCamera PinholeCamera::scaled_to(int width_l, int height_l) const {
  const double sx = static_cast<double>(width_l) / width;
  const double sy = static_cast<double>(height_l) / height;
  return {fx * sx, fy * sy, cx * sx, cy * sy, width_l, height_l};
}

PinholeCamera PinholeCamera::cropped(int x0, int y0, int crop_width, int crop_height) const {
  return {fx, fy, cx - x0, cy - y0, crop_width, crop_height};
}

Eigen::Vector2d PinholeCamera::scale_pixel(const Eigen::Vector2d& uv, int width_l, int height_l) const {
  return {uv.x() * width_l / width, uv.y() * height_l / height};
}

Eigen::Vector2d PinholeCamera::project_unbounded(const Eigen::Vector3d& p) const {
  return {fx * p.x() / p.z() + cx, fy * p.y() / p.z() + cy};
}

bool PinholeCamera::inside(const Eigen::Vector2d& uv) const {
  return uv.x() >= -0.5 && uv.x() < width - 0.5 && uv.y() >= -0.5 && uv.y() < height - 0.5;
}

std::optional<Eigen::Vector2d> PinholeCamera::project(const Eigen::Vector3d& p_cam,
                                                      double min_depth_m) const {
  if (!(p_cam.z() > min_depth_m)) return std::nullopt;
  Eigen::Vector2d uv = project_unbounded(p_cam);
  if (!inside(uv)) return std::nullopt;
  return uv;
}

Eigen::Vector3d PinholeCamera::ray_unnormalised(const Eigen::Vector2d& uv) const {
  return {(uv.x() - cx) / fx, (uv.y() - cy) / fy, 1.0};
}

Eigen::Vector3d PinholeCamera::ray_unit(const Eigen::Vector2d& uv) const {
  return ray_unnormalised(uv).normalized();
}

Eigen::Vector3d PinholeCamera::unproject(const Eigen::Vector2d& uv, double depth_m) const {
  return depth_m * ray_unnormalised(uv);
}

Eigen::Matrix3Xf PinholeCamera::rays_unnormalised() const {
  Eigen::Matrix3Xf rays(3, static_cast<Eigen::Index>(width) * height);
  for (int r = 0; r < height; ++r)
    for (int c = 0; c < width; ++c)
      rays.col(static_cast<Eigen::Index>(r) * width + c) = ray_unnormalised({c, r}).cast<float>();
  return rays;
}

Eigen::Matrix3Xf PinholeCamera::rays_unit() const { return rays_unnormalised().colwise().normalized(); }

int Projection::count_valid() const { return static_cast<int>(std::count(valid.begin(), valid.end(), true)); }

Projection project_points(const PinholeCamera& camera, const Eigen::Matrix3Xf& points_cam,
                          double min_depth_m) {
  Projection out;
  const Eigen::Index n = points_cam.cols();
  out.uv.resize(2, n);
  out.depth_m = points_cam.row(2).transpose();
  out.valid.assign(static_cast<size_t>(n), false);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3d p = points_cam.col(i).cast<double>();
    if (!(p.z() > min_depth_m)) continue;
    const Eigen::Vector2d uv = camera.project_unbounded(p);
    out.uv.col(i) = uv.cast<float>();
    out.valid[static_cast<size_t>(i)] = camera.inside(uv);
  }
  return out;
}

}  // namespace i2p::geometry
