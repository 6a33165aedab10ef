// Point-cloud operations of the KPFCNN backbone, in C++ (Eigen, no LibTorch): sampling to a fixed count, grid
// subsampling (KPConv's barycentre per occupied cell), radius neighbours on a hash grid, and the four-level
// pyramid the network consumes. All coordinates are metres in the cloud's frame.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <vector>

#include "i2p/model/config.hpp"

namespace i2p::model {

// Exactly `count` points drawn from the n points at xyz (stride floats apart, x y z first): a random
// permutation prefix when n >= count, otherwise every point once plus random repeats (the protocol's
// "randomly sampled, with repetition when fewer"). Deterministic in seed. n must be >= 1.
Eigen::Matrix3Xf sample_fixed_count(const float* xyz, size_t n, int stride, int count, std::uint64_t seed);

struct GridSubsampling {
  Eigen::Matrix3Xf centroids;  // barycentre of the points of each occupied cell, in first-appearance order
  std::vector<int> cell_of_point;  // for every input point, the index of its cell's centroid
};
// Cells are the cubes [k * cell_m, (k + 1) * cell_m) on each axis. cell_m > 0.
GridSubsampling grid_subsample(const Eigen::Matrix3Xf& points, double cell_m);

// For every query, the indices of up to max_k support points within radius_m, nearest first, padded with
// supports.cols() (the "shadow" index). Row-major queries.cols() x max_k.
std::vector<int> radius_neighbors(const Eigen::Matrix3Xf& queries, const Eigen::Matrix3Xf& supports,
                                  double radius_m, int max_k);

struct PointLevel {
  Eigen::Matrix3Xf points;          // 3 x N_l
  std::vector<int> conv_neighbors;  // N_l x max_neighbors into this level (pad = N_l)
  std::vector<int> pool_neighbors;  // level > 0: N_l x max_neighbors into level l-1 (pad = N_{l-1})
  std::vector<int> parent;          // level < 3: for each point, its cell's point on level l+1
  int count() const { return static_cast<int>(points.cols()); }
};

struct PointPyramid {
  std::array<PointLevel, kLevels> levels;
  int max_neighbors = 0;
};

// Level 0: grid_subsample(cloud, point_grid_m[0]), capped at max_level0_points (deterministic random subset);
// level l: grid_subsample(level l-1, point_grid_m[l]). Radii: conv_radius * point_grid_m[l] on each level,
// and for pooling into level l the radius of level l-1 (KPConv's strided convolution). cloud must be
// non-empty.
PointPyramid build_pyramid(const Eigen::Matrix3Xf& cloud, const ModelConfig& config, std::uint64_t seed);

}  // namespace i2p::model
