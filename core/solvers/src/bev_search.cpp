#include "i2p/solvers/bev_search.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

namespace i2p::solvers {

cv::Mat BevGrid::raster(const std::vector<Eigen::Vector2f>& xz, const std::vector<float>& w, double blur,
                        double highpass) const {
  cv::Mat m = cv::Mat::zeros(size_, size_, CV_32F);
  for (size_t i = 0; i < xz.size(); ++i) {
    const int c = static_cast<int>(std::floor(xz[i].x() / cell_)) + size_ / 2;
    const int r = static_cast<int>(std::floor(xz[i].y() / cell_)) + size_ / 2;
    if (c >= 0 && r >= 0 && c < size_ && r < size_) m.at<float>(r, c) += w[i];
  }
  cv::Mat occ;
  cv::exp(m * (-1.0 / 3.0), occ);
  occ = 1.0 - occ;
  if (blur > 0) cv::GaussianBlur(occ, occ, cv::Size(0, 0), blur);
  if (highpass >
      0) {  // band-pass: where structure is, relative to its surroundings (dense vegetation saturates)
    cv::Mat low;
    cv::GaussianBlur(occ, low, cv::Size(0, 0), highpass);
    occ -= low;
  }
  return occ;
}

std::vector<BevPeak> bev_search(const std::vector<Eigen::Vector2f>& cloud_xz,
                                const std::vector<float>& cloud_w,
                                const std::vector<Eigen::Vector2f>& surf_xz, const std::vector<float>& surf_w,
                                const BevSearchSettings& s, int count) {
  const BevGrid grid(s.size, s.cell_m);
  // Correlating blur(map) with blur(template) equals correlating the map blurred by sqrt(2) sigma with the
  // raw template (Gaussians compose), so only the map is blurred, once.
  const cv::Mat map = grid.raster(cloud_xz, cloud_w, std::sqrt(2.0) * s.blur_cells, s.highpass_cells);
  cv::Mat map_f;
  cv::dft(map, map_f, 0);
  const int n = grid.size();
  const int window = static_cast<int>(std::ceil(s.radius_m / grid.cell()));
  const int bins = static_cast<int>(std::lround(360.0 / s.yaw_step_deg));
  std::vector<BevPeak> per_bin(static_cast<size_t>(bins)), per_bin_second(static_cast<size_t>(bins));
  std::vector<Eigen::Vector2f> rotated(surf_xz.size());
  cv::Mat tmpl_f, prod, corr;
  // The two strongest translations of bin b's correlation (at least 4 m apart: repetitive streets have
  // several); at(dr, dc) reads its value at the camera's cell offset (dr, dc).
  auto peaks_of_bin = [&](int b, double yaw, auto at) {
    BevPeak first, second;
    first.score = second.score = -1;
    first.yaw = second.yaw = yaw;
    for (int dr = -window; dr <= window; ++dr)
      for (int dc = -window; dc <= window; ++dc) {
        if (dr * dr + dc * dc > window * window) continue;
        const float v = at(dr, dc);
        const Eigen::Vector2d u(dc * grid.cell(), dr * grid.cell());
        if (v > first.score) {
          if ((u - first.u).norm() >= 4.0) second = first;
          first.score = v;
          first.u = u;
        } else if (v > second.score && (u - first.u).norm() >= 4.0) {
          second.score = v;
          second.u = u;
        }
      }
    per_bin[static_cast<size_t>(b)] = first;
    per_bin_second[static_cast<size_t>(b)] = second;
  };
  // With an even number of bins, bin b + bins/2 is bin b turned by 180 deg: its rotated points are exactly
  // the negated ones, whose raster is t'(c) = t(-1 - c) (cells are floor(x / cell)), so its correlation is
  // IDFT(M T)(u - (1, 1)) instead of IDFT(M conj(T))(u): one template and one forward DFT serve both bins.
  const bool paired = bins % 2 == 0;
  for (int b = 0; b < (paired ? bins / 2 : bins); ++b) {
    const double yaw = -M_PI + (b + 0.5) * 2 * M_PI / bins;
    const float c = static_cast<float>(std::cos(yaw)), sn = static_cast<float>(std::sin(yaw));
    // R^T X for R = R_y(yaw): x' = c x - s z, z' = s x + c z.
    for (size_t i = 0; i < surf_xz.size(); ++i)
      rotated[i] = {c * surf_xz[i].x() - sn * surf_xz[i].y(), sn * surf_xz[i].x() + c * surf_xz[i].y()};
    const cv::Mat tmpl = grid.raster(rotated, surf_w, 0.0, 0.0);
    cv::dft(tmpl, tmpl_f, 0);
    cv::mulSpectrums(map_f, tmpl_f, prod, 0, true);
    cv::idft(prod, corr, cv::DFT_REAL_OUTPUT | cv::DFT_SCALE);
    // corr(u) = sum_c map(c + u) tmpl(c): u is the camera's cell offset in the cloud frame (wrapped).
    peaks_of_bin(b, yaw, [&](int dr, int dc) { return corr.at<float>((dr + n) % n, (dc + n) % n); });
    if (paired) {
      cv::mulSpectrums(map_f, tmpl_f, prod, 0, false);
      cv::idft(prod, corr, cv::DFT_REAL_OUTPUT | cv::DFT_SCALE);
      peaks_of_bin(b + bins / 2, -M_PI + (b + bins / 2 + 0.5) * 2 * M_PI / bins, [&](int dr, int dc) {
        return corr.at<float>((dr - 1 + 2 * n) % n, (dc - 1 + 2 * n) % n);
      });
    }
  }
  // Non-maximum suppression in heading and translation jointly: a peak is dropped only when a stronger one
  // lies within 2.5 heading bins *and* 4 m of it. (Suppressing over heading alone lost the true peak on
  // straight roads, where a wrong translation 6-10 degrees off scores higher.)
  std::vector<BevPeak> all = per_bin;
  for (const auto& h : per_bin_second)
    if (h.score > 0) all.push_back(h);
  std::sort(all.begin(), all.end(), [](const auto& a, const auto& b) { return a.score > b.score; });
  const double yaw_window = 2.5 * 2 * M_PI / bins;
  std::vector<BevPeak> peaks;
  for (const auto& h : all) {
    if (static_cast<int>(peaks.size()) >= count) break;
    bool suppressed = false;
    for (const auto& p : peaks)
      if (std::abs(std::remainder(h.yaw - p.yaw, 2 * M_PI)) < yaw_window && (h.u - p.u).norm() < 4.0)
        suppressed = true;
    if (!suppressed) peaks.push_back(h);
  }
  return peaks;
}

std::vector<BevPeak> bev_search_scaled(const std::vector<Eigen::Vector2f>& reference_xz,
                                       const std::vector<float>& reference_w,
                                       const std::vector<Eigen::Vector2f>& template_xz,
                                       const std::vector<float>& template_w, const BevSearchSettings& s,
                                       const std::vector<double>& scales, int count) {
  std::vector<BevPeak> all;
  std::vector<Eigen::Vector2f> scaled(template_xz.size());
  for (const double k : scales) {
    for (size_t i = 0; i < template_xz.size(); ++i) scaled[i] = template_xz[i] * static_cast<float>(k);
    const auto peaks = bev_search(reference_xz, reference_w, scaled, template_w, s, count);
    all.insert(all.end(), peaks.begin(), peaks.end());
  }
  std::stable_sort(all.begin(), all.end(), [](const auto& a, const auto& b) { return a.score > b.score; });
  const double half_bin = 0.5 * s.yaw_step_deg * M_PI / 180.0;
  std::vector<BevPeak> out;
  for (const auto& h : all) {
    if (static_cast<int>(out.size()) >= count) break;
    bool same = false;
    for (const auto& p : out)
      same |= std::abs(std::remainder(h.yaw - p.yaw, 2 * M_PI)) < half_bin && (h.u - p.u).norm() < s.cell_m;
    if (!same) out.push_back(h);
  }
  return out;
}

}  // namespace i2p::solvers
