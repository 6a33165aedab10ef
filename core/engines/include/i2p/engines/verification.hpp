// Checks of a registration result that do not rely on the engine's own objective.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <functional>
#include <optional>
#include <vector>

#include "i2p/data/protocol.hpp"
#include "i2p/geometry/camera.hpp"
#include "i2p/geometry/pose.hpp"

namespace i2p::engines {

// The agreement's constants, shared with the engines' variants of it (the geometric engine's facing
// agreement): structure lies at least kAgreementGroundBandM above the ground (m); points nearer the camera
// than kAgreementMinDepthM (m) are not projected; visible: within max(kVisibleBehindM, kVisibleBehindRel x
// the nearest) behind the nearest point of its kAgreementCellPx square cell; agreeing: within
// max(kAgreeToleranceM, kAgreeToleranceRel x the prior's depth).
inline constexpr double kAgreementGroundBandM = 0.3, kAgreementMinDepthM = 0.5;
inline constexpr int kAgreementCellPx = 4;
inline constexpr float kVisibleBehindM = 0.3f, kVisibleBehindRel = 0.03f;
inline constexpr double kAgreeToleranceM = 0.5, kAgreeToleranceRel = 0.1;

// The agreement's image grid, one definition for every variant of the agreement: the pixel of a camera-frame
// point, and the visible-surface z-buffer (the nearest point per kAgreementCellPx square cell). Use: clear(),
// add() every projected point of one pose, then ask visible() of each.
class AgreementGrid {
 public:
  struct Pixel {
    int col, row;
  };
  explicit AgreementGrid(const geometry::PinholeCamera& camera);
  // The pixel of p_cam (m, camera frame), rounded to the nearest; none nearer than kAgreementMinDepthM or
  // outside the image.
  std::optional<Pixel> pixel(const Eigen::Vector3d& p_cam) const;
  void clear();                             // forget every point added
  void add(Pixel px, float z_m);            // a projected point at camera depth z_m takes part
  bool visible(Pixel px, float z_m) const;  // within the visible margin behind its cell's nearest point
  float nearest_m(Pixel px) const;          // its cell's nearest depth added (m); infinity where none

 private:
  geometry::PinholeCamera camera_;
  int cells_wide_;
  std::vector<float> zmin_m_;  // per cell, the nearest depth added (m); infinity where none
  size_t cell(Pixel px) const;
};

// Structure: a cloud point (y down, gravity-aligned frame) at least kAgreementGroundBandM above the ground.
inline bool is_agreement_structure(float cloud_y_m, double cloud_ground_y_m) {
  return cloud_y_m <= cloud_ground_y_m - kAgreementGroundBandM;
}
// Adds the cloud's structure points (cloud_xyz_m, is_agreement_structure against cloud_ground_y_m) that land
// in the image under T_cam_cloud to grid, and calls on_point(index, pixel, p_cam) for each of them.
template <class OnPoint>
void add_structure(AgreementGrid& grid, const Eigen::Matrix3Xf& cloud_xyz_m,
                   const geometry::Pose& T_cam_cloud, double cloud_ground_y_m, OnPoint&& on_point) {
  const Eigen::Matrix3d R = T_cam_cloud.rotation();
  const Eigen::Vector3d t = T_cam_cloud.translation_m();
  for (Eigen::Index j = 0; j < cloud_xyz_m.cols(); ++j) {
    if (!is_agreement_structure(cloud_xyz_m(1, j), cloud_ground_y_m)) continue;
    const Eigen::Vector3d p = R * cloud_xyz_m.col(j).cast<double>() + t;
    const auto px = grid.pixel(p);
    if (!px) continue;
    grid.add(*px, static_cast<float>(p.z()));
    on_point(j, *px, p);
  }
}
inline void add_structure(AgreementGrid& grid, const Eigen::Matrix3Xf& cloud_xyz_m,
                          const geometry::Pose& T_cam_cloud, double cloud_ground_y_m) {
  add_structure(grid, cloud_xyz_m, T_cam_cloud, cloud_ground_y_m,
                [](Eigen::Index, AgreementGrid::Pixel, const Eigen::Vector3d&) {});
}

// Agreeing: the cloud's camera depth, times the prior's scale there (m), within max(kAgreeToleranceM,
// kAgreeToleranceRel x the prior's depth) of the prior's depth prior_depth_m.
inline bool depth_agrees(double scaled_cloud_depth_m, double prior_depth_m) {
  return std::abs(scaled_cloud_depth_m - prior_depth_m) <
         std::max(kAgreeToleranceM, kAgreeToleranceRel * prior_depth_m);
}

// An independent check of a pose that the network's own correspondences cannot give (a PnP fits its own
// keypoints whatever the pose): cloud points projected under T_cam_cloud into the image, and the share of
// them, where the prior has depth, whose camera depth agrees with the prior's within max(0.5 m, 10 %). Ground
// points (within 0.3 m of the cloud's ground height; the frame is gravity-aligned, y down) are left out: the
// ground agrees under any yaw and ground-plane shift. Only the visible surface counts: per 4 x 4 pixel cell,
// the nearest projected point and those within max(0.3 m, 3 %) behind it (a LiDAR sees through foliage and
// fences, and round corners, where the camera does not).
// A correct pose scores about 0.65-0.9 on the protocol's data and a wrong one well below. Every projected
// point takes part in the z-buffer; at most max_points of them (every k-th) are tested, the visible ones of
// those.
struct PriorAgreement {
  double share = 0;  // in [0, 1]
  int tested = 0;    // points in the image with prior depth
};
// prior_scale: the prior's estimated global scale error k (prior depth = k * true depth), when the caller has
// one: the cloud's depths are multiplied by it before the comparison (a 5 % scale error would otherwise fail
// every point beyond 10 m). cloud_ground_y_m: ground_height_y(input.cloud.xyz_m) when the caller has it
// already (an engine checks many poses of one cloud); computed when absent.
PriorAgreement prior_agreement(const data::RegistrationInput& input, const geometry::Pose& T_cam_cloud,
                               int max_points = 4000, double prior_scale = 1.0,
                               std::optional<double> cloud_ground_y_m = std::nullopt);
// The same with a per-pixel scale k(col, row) (e.g. a smooth scale field an engine estimated).
PriorAgreement prior_agreement(const data::RegistrationInput& input, const geometry::Pose& T_cam_cloud,
                               int max_points, const std::function<double(int col, int row)>& prior_scale_at,
                               std::optional<double> cloud_ground_y_m = std::nullopt);

// The same for the pose slid along the camera's optical axis by each of slides_m (m, + = the camera moves
// forward: camera-frame points move by -d along z), one result per slide, the cloud transformed once.
// max_projected > 0: only about that many of the cloud's structure points (every k-th) take part at all, the
// z-buffer included (a coarser, cheaper figure: compare only figures made alike).
std::vector<PriorAgreement> prior_agreement_slid(
    const data::RegistrationInput& input, const geometry::Pose& T_cam_cloud,
    const std::vector<double>& slides_m, int max_points,
    const std::function<double(int col, int row)>& prior_scale_at,
    std::optional<double> cloud_ground_y_m = std::nullopt, int max_projected = 0);

}  // namespace i2p::engines
