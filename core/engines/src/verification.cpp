#include "i2p/engines/verification.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "i2p/engines/surface_lifting.hpp"

namespace i2p::engines {

AgreementGrid::AgreementGrid(const geometry::PinholeCamera& camera)
    : camera_(camera),
      cells_wide_((camera.width + kAgreementCellPx - 1) / kAgreementCellPx),
      zmin_m_(static_cast<size_t>(cells_wide_) *
                  static_cast<size_t>((camera.height + kAgreementCellPx - 1) / kAgreementCellPx),
              std::numeric_limits<float>::infinity()) {}

std::optional<AgreementGrid::Pixel> AgreementGrid::pixel(const Eigen::Vector3d& p_cam) const {
  if (!(p_cam.z() > kAgreementMinDepthM)) return std::nullopt;  // behind the camera, or NaN
  const auto uv = camera_.project(p_cam, kAgreementMinDepthM);
  if (!uv) return std::nullopt;
  const Pixel px{static_cast<int>(std::lround(uv->x())), static_cast<int>(std::lround(uv->y()))};
  if (px.col < 0 || px.row < 0 || px.col >= camera_.width || px.row >= camera_.height) return std::nullopt;
  return px;
}

void AgreementGrid::clear() {
  std::fill(zmin_m_.begin(), zmin_m_.end(), std::numeric_limits<float>::infinity());
}

size_t AgreementGrid::cell(Pixel px) const {
  return static_cast<size_t>(px.row / kAgreementCellPx) * static_cast<size_t>(cells_wide_) +
         static_cast<size_t>(px.col / kAgreementCellPx);
}

void AgreementGrid::add(Pixel px, float z_m) {
  float& z = zmin_m_[cell(px)];
  z = std::min(z, z_m);
}

float AgreementGrid::nearest_m(Pixel px) const { return zmin_m_[cell(px)]; }

bool AgreementGrid::visible(Pixel px, float z_m) const {
  const float front = zmin_m_[cell(px)];
  return !(z_m > front + std::max(kVisibleBehindM, kVisibleBehindRel * front));
}

PriorAgreement prior_agreement(const data::RegistrationInput& input, const geometry::Pose& T_cam_cloud,
                               int max_points, double prior_scale, std::optional<double> cloud_ground_y_m) {
  return prior_agreement(
      input, T_cam_cloud, max_points, [prior_scale](int, int) { return prior_scale; }, cloud_ground_y_m);
}

PriorAgreement prior_agreement(const data::RegistrationInput& input, const geometry::Pose& T_cam_cloud,
                               int max_points, const std::function<double(int col, int row)>& prior_scale_at,
                               std::optional<double> cloud_ground_y_m) {
  return prior_agreement_slid(input, T_cam_cloud, {0.0}, max_points, prior_scale_at, cloud_ground_y_m)
      .front();
}

std::vector<PriorAgreement> prior_agreement_slid(
    const data::RegistrationInput& input, const geometry::Pose& T_cam_cloud,
    const std::vector<double>& slides_m, int max_points,
    const std::function<double(int col, int row)>& prior_scale_at, std::optional<double> cloud_ground_y_m,
    int max_projected) {
  std::vector<PriorAgreement> out(slides_m.size());
  const data::DepthPrior& prior = *input.prior;
  if (prior.empty() || prior.width() != input.camera.width || prior.height() != input.camera.height ||
      input.cloud.size() == 0)
    return out;
  const Eigen::Index n = input.cloud.size();
  const Eigen::Matrix3d R = T_cam_cloud.rotation();
  const Eigen::Vector3d t = T_cam_cloud.translation_m();
  // Ground points agree with the prior's ground under any yaw and ground-plane shift: only structure counts.
  const double ground_y = cloud_ground_y_m ? *cloud_ground_y_m : ground_height_y(input.cloud.xyz_m);
  // Only the visible surface is compared (AgreementGrid): a LiDAR sees through foliage and fences and round
  // corners that the camera does not; those points are not evidence against a pose.
  AgreementGrid grid(input.camera);
  struct Hit {
    AgreementGrid::Pixel px;
    float z;
  };
  std::vector<Hit> hits;
  hits.reserve(static_cast<size_t>(n / 4));
  // One pose's figure: for_each_point(visit) calls visit(p) with every structure point p in the camera frame.
  auto measure = [&](auto&& for_each_point, double dz) {
    grid.clear();
    hits.clear();
    for_each_point([&](const Eigen::Vector3d& p0) {
      const Eigen::Vector3d p(p0.x(), p0.y(), p0.z() - dz);
      const auto px = grid.pixel(p);
      if (!px) return;
      grid.add(*px, static_cast<float>(p.z()));
      hits.push_back({*px, static_cast<float>(p.z())});
    });
    const size_t stride = std::max<size_t>(1, hits.size() / static_cast<size_t>(std::max(1, max_points)));
    int agree = 0;
    PriorAgreement o;
    for (size_t k = 0; k < hits.size(); k += stride) {
      const Hit& h = hits[k];
      if (!grid.visible(h.px, h.z)) continue;
      const double d = prior.depth_m.at(h.px.col, h.px.row);
      if (!(d > 0)) continue;
      ++o.tested;
      if (depth_agrees(prior_scale_at(h.px.col, h.px.row) * h.z, d)) ++agree;
    }
    o.share = o.tested ? static_cast<double>(agree) / o.tested : 0.0;
    return o;
  };
  auto is_structure = [&](Eigen::Index i) {
    return is_agreement_structure(input.cloud.xyz_m(1, i), ground_y);
  };
  if (slides_m.size() == 1 && max_projected <= 0) {  // one pose: transform the points as they are visited
    out[0] = measure(
        [&](auto&& visit) {
          for (Eigen::Index i = 0; i < n; ++i)
            if (is_structure(i)) visit(R * input.cloud.xyz_m.col(i).cast<double>() + t);
        },
        slides_m[0]);
    return out;
  }
  std::vector<Eigen::Vector3d> structure;  // the cloud's structure points in the camera frame, once
  structure.reserve(static_cast<size_t>(n / 2));
  for (Eigen::Index i = 0; i < n; ++i)
    if (is_structure(i)) structure.push_back(R * input.cloud.xyz_m.col(i).cast<double>() + t);
  if (max_projected > 0 && structure.size() > static_cast<size_t>(max_projected)) {
    const size_t every = (structure.size() + max_projected - 1) / static_cast<size_t>(max_projected);
    size_t kept = 0;
    for (size_t i = 0; i < structure.size(); i += every) structure[kept++] = structure[i];
    structure.resize(kept);
  }
  for (size_t k = 0; k < slides_m.size(); ++k)
    out[k] = measure(
        [&](auto&& visit) {
          for (const Eigen::Vector3d& p : structure) visit(p);
        },
        slides_m[k]);
  return out;
}

}  // namespace i2p::engines
