// A point cloud: 3 x N float coordinates in metres (frame named by the holder) and optional per-point
// intensity (reflectance in [0, 1] for KITTI; empty when absent).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <filesystem>

#include "i2p/common/result.hpp"
#include "i2p/data/random.hpp"

namespace i2p::data {

struct PointCloud {
  Eigen::Matrix3Xf xyz_m;
  Eigen::VectorXf intensity;  // size 0 or N

  Eigen::Index size() const { return xyz_m.cols(); }
  bool has_intensity() const { return intensity.size() == xyz_m.cols() && intensity.size() > 0; }
};

// KITTI velodyne .bin: packed little-endian float32 (x, y, z, reflectance) per point.
Result<PointCloud> read_kitti_bin(const std::filesystem::path& path);
// Packed little-endian float32 with 3 (xyz) or 4 (xyzi) values per point; rejects non-finite values. With
// `box`, also the points' bounding_box (computed in the same pass where the layout allows).
Result<PointCloud> parse_packed_float32(const void* data, size_t bytes, int floats_per_point,
                                        Eigen::AlignedBox3f* box = nullptr);
// The smallest axis-aligned box holding every point (metres; empty for an empty cloud). Precondition: every
// coordinate is finite (parse_packed_float32 ensures it); a NaN gives an unspecified box.
Eigen::AlignedBox3f bounding_box(const PointCloud& cloud);

// Voxel grid: points falling into the same cube of side voxel_m are replaced by their centroid (intensity
// averaged too), like Open3D's voxel_down_sample used by the baselines. Output order is deterministic.
PointCloud voxel_downsample(const PointCloud& cloud, double voxel_m);

// Exactly n points drawn at random: without repetition when the cloud has at least n points, otherwise every
// point once plus random repeats (the baselines' "sampled to 40,960 with repetition when fewer").
// Precondition: the cloud is non-empty.
PointCloud sample_points(const PointCloud& cloud, Eigen::Index n, Rng& rng);

}  // namespace i2p::data
