#include "i2p/synth/dataset_writer.hpp"

#include <algorithm>
#include <fstream>

#include "i2p/data/npy.hpp"

namespace i2p::synth {

namespace fs = std::filesystem;

Status write_kitti_frame(const SyntheticFrame& f, const fs::path& root, const std::string& id) {
  const fs::path t = root / "training";
  std::error_code ec;
  for (const char* d : {"image_2", "velodyne", "calib", "depth", "confidence", "depth_gt"}) {
    fs::create_directories(t / d, ec);
    if (ec) return io_error("cannot create " + (t / d).string() + ": " + ec.message());
  }
  if (auto st = data::write_png(t / "image_2" / (id + ".png"), f.image); !st) return st;
  {
    std::ofstream bin(t / "velodyne" / (id + ".bin"), std::ios::binary);
    for (Eigen::Index i = 0; i < f.cloud_velo.size(); ++i) {
      const float p[4] = {f.cloud_velo.xyz_m(0, i), f.cloud_velo.xyz_m(1, i), f.cloud_velo.xyz_m(2, i),
                          f.cloud_velo.intensity[i]};
      bin.write(reinterpret_cast<const char*>(p), sizeof p);
    }
    if (!bin) return io_error("cannot write " + (t / "velodyne" / (id + ".bin")).string());
  }
  {
    std::ofstream calib(t / "calib" / (id + ".txt"));
    calib << kitti_calibration_text(f);
    if (!calib) return io_error("cannot write " + (t / "calib" / (id + ".txt")).string());
  }
  const std::vector<long> shape = {f.depth_gt_m.height, f.depth_gt_m.width};
  if (auto st = data::write_npy(t / "depth" / (id + ".npy"), shape, f.prior.prior.depth_m.values); !st)
    return st;
  if (auto st = data::write_npy(t / "confidence" / (id + ".npy"), shape, f.prior.uncertainty.values); !st)
    return st;
  return data::write_npy(t / "depth_gt" / (id + ".npy"), shape, f.depth_gt_m.values);
}

ScanStats scan_stats(const data::PointCloud& cloud, const geometry::Pose& T_cam_velo,
                     const geometry::PinholeCamera& camera) {
  ScanStats s;
  s.points = static_cast<long>(cloud.size());
  if (s.points == 0) return s;
  const auto proj = geometry::project_points(camera, T_cam_velo.apply(cloud.xyz_m), 0.1);
  std::vector<float> ranges(static_cast<size_t>(cloud.size()));
  const double edges[4] = {10, 20, 40, 80};
  for (Eigen::Index i = 0; i < cloud.size(); ++i) {
    const float r = cloud.xyz_m.col(i).norm();
    ranges[static_cast<size_t>(i)] = r;
    int bin = 0;
    while (bin < 4 && r >= edges[bin]) ++bin;
    s.range_share[bin] += 1;
    s.ground_share += cloud.xyz_m(2, i) < -1.4f ? 1 : 0;
    s.mean_intensity += cloud.has_intensity() ? cloud.intensity[i] : 0;
  }
  const double n = static_cast<double>(s.points);
  for (double& b : s.range_share) b /= n;
  s.ground_share /= n;
  s.mean_intensity /= n;
  s.frustum_share = proj.count_valid() / n;
  std::nth_element(ranges.begin(), ranges.begin() + static_cast<long>(ranges.size() / 2), ranges.end());
  s.median_range_m = ranges[ranges.size() / 2];
  return s;
}

data::ImageRgb8 lidar_overlay(const data::ImageRgb8& image, const data::PointCloud& cloud,
                              const geometry::Pose& T_cam_velo, const geometry::PinholeCamera& camera) {
  data::ImageRgb8 out = image;
  const auto proj = geometry::project_points(camera, T_cam_velo.apply(cloud.xyz_m), 0.5);
  for (Eigen::Index i = 0; i < cloud.size(); ++i) {
    if (!proj.valid[static_cast<size_t>(i)]) continue;
    const int c = static_cast<int>(std::lround(proj.uv(0, i))),
              r = static_cast<int>(std::lround(proj.uv(1, i)));
    // Hue from red (near) to blue (far) on a log scale of 2..80 m.
    const double t = std::clamp(std::log(proj.depth_m[i] / 2.0) / std::log(40.0), 0.0, 1.0);
    const auto red = static_cast<std::uint8_t>(255 * std::clamp(2.0 - 3.0 * t, 0.0, 1.0));
    const auto green = static_cast<std::uint8_t>(255 * std::clamp(1.5 - 3.0 * std::abs(t - 0.5), 0.0, 1.0));
    const auto blue = static_cast<std::uint8_t>(255 * std::clamp(3.0 * t - 1.0, 0.0, 1.0));
    for (int dr = 0; dr <= 1; ++dr)
      for (int dc = 0; dc <= 1; ++dc) {
        const int rr = std::min(r + dr, out.height - 1), cc = std::min(c + dc, out.width - 1);
        std::uint8_t* p = &out.rgb[(static_cast<size_t>(rr) * out.width + cc) * 3];
        p[0] = red;
        p[1] = green;
        p[2] = blue;
      }
  }
  return out;
}

}  // namespace i2p::synth
