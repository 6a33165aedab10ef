// Pinhole camera: intrinsics (pixels) and the image size they belong to.
// Pixel convention: a camera-frame point (x, y, z), z > 0, projects to (u, v) = (fx x/z + cx, fy y/z + cy);
// pixel (col, row) has its centre at (u, v) = (col, row), so a projection is inside the image when
// -0.5 <= u < width - 0.5 and -0.5 <= v < height - 0.5, and it falls in pixel (round(u), round(v)).
#pragma once

#include <Eigen/Core>
#include <optional>
#include <vector>

namespace i2p::geometry {

struct PinholeCamera {
  double fx = 0, fy = 0, cx = 0, cy = 0;  // pixels
  int width = 0, height = 0;              // pixels

  Eigen::Matrix3d K() const;
  static PinholeCamera from_K(const Eigen::Matrix3d& K, int width, int height);
  bool valid() const;  // positive focal lengths and size

  // The paper's scaling of intrinsics to a feature (or resized image) resolution W_l x H_l (Sec. III-B):
  // f_x^l = f_x W_l / W, f_y^l = f_y H_l / H, c_x^l = c_x W_l / W, c_y^l = c_y H_l / H.
  PinholeCamera scaled_to(int width_l, int height_l) const;
  // Crop of a width x height window whose top-left pixel is (x0, y0): the principal point moves by the
  // offset.
  PinholeCamera cropped(int x0, int y0, int crop_width, int crop_height) const;

  // The pixel transform matching scaled_to (u' = u W_l / W, v' = v H_l / H) and cropped (u' = u - x0).
  Eigen::Vector2d scale_pixel(const Eigen::Vector2d& uv, int width_l, int height_l) const;

  // Projection of one camera-frame point; nullopt when z <= min_depth_m or outside the image.
  std::optional<Eigen::Vector2d> project(const Eigen::Vector3d& p_cam, double min_depth_m = 1e-6) const;
  // Projection of a point regardless of the image bounds (requires z != 0).
  Eigen::Vector2d project_unbounded(const Eigen::Vector3d& p_cam) const;
  bool inside(const Eigen::Vector2d& uv) const;

  // Camera-frame point at z-depth depth_m along the ray of pixel (u, v): depth * [r_x, r_y, 1].
  Eigen::Vector3d unproject(const Eigen::Vector2d& uv, double depth_m) const;
  // The paper's ray coordinate (Eq. 1-2): unnormalised [r_x, r_y, 1] with r_x = (u - c_x)/f_x, r_y = (v -
  // c_y)/f_y, and its unit-length version d = d~ / ||d~||.
  Eigen::Vector3d ray_unnormalised(const Eigen::Vector2d& uv) const;
  Eigen::Vector3d ray_unit(const Eigen::Vector2d& uv) const;
  // Rays for every pixel centre, row-major (index = row * width + col), 3 x (width*height).
  Eigen::Matrix3Xf rays_unnormalised() const;
  Eigen::Matrix3Xf rays_unit() const;
};

// Projection of many camera-frame points (3xN) with a validity mask (in front and inside the image).
struct Projection {
  Eigen::Matrix2Xf uv;      // pixel coordinates (meaningless where !valid)
  Eigen::VectorXf depth_m;  // camera z of each point
  std::vector<bool> valid;  // z > min_depth_m and inside the image
  int count_valid() const;
};
Projection project_points(const PinholeCamera& camera, const Eigen::Matrix3Xf& points_cam,
                          double min_depth_m = 0.1);

}  // namespace i2p::geometry
