#include "i2p/engines/surface_lifting.hpp"

#include <algorithm>
#include <vector>

namespace i2p::engines {

LiftedSurface lift_surface(const data::RegistrationInput& in, const LiftSettings& s) {
  const auto& prior = in.prior;
  std::vector<Eigen::Vector3f> pts;
  std::vector<float> w;
  for (int r = s.stride_px / 2; r < prior.height(); r += s.stride_px)
    for (int c = s.stride_px / 2; c < prior.width(); c += s.stride_px) {
      const float d = prior.depth_m.at(c, r), conf = prior.confidence.at(c, r);
      if (!(d >= s.min_depth_m && d <= s.max_depth_m) || conf < s.min_confidence) continue;
      pts.push_back((in.camera.ray_unnormalised({c, r}) * d).cast<float>());  // Eq. (5): p = z d~
      w.push_back(conf);
    }
  LiftedSurface out;
  out.points.resize(3, static_cast<Eigen::Index>(pts.size()));
  out.weights.resize(static_cast<Eigen::Index>(pts.size()));
  for (size_t i = 0; i < pts.size(); ++i) {
    out.points.col(static_cast<Eigen::Index>(i)) = pts[i];
    out.weights[static_cast<Eigen::Index>(i)] = w[i];
  }
  return out;
}

double ground_height_y(const Eigen::Matrix3Xf& pts) {
  constexpr double kBin = 0.05, kMax = 4.0;
  std::vector<int> hist(static_cast<size_t>(kMax / kBin), 0);
  for (Eigen::Index i = 0; i < pts.cols(); ++i) {
    const double y = pts(1, i);
    if (y > 0.5 && y < kMax) ++hist[static_cast<size_t>(y / kBin)];
  }
  const auto best = std::max_element(hist.begin(), hist.end());
  if (*best == 0) return 1.65;
  return (static_cast<double>(best - hist.begin()) + 0.5) * kBin;
}

}  // namespace i2p::engines
