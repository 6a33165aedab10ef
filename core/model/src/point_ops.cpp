#include "i2p/model/point_ops.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>
#include <unordered_map>

namespace i2p::model {

namespace {

struct CellKey {
  std::int64_t x, y, z;
};

// 21 bits per axis (cells of a few cm over +-50 km are far beyond any scan).
std::uint64_t pack(const CellKey& k) {
  constexpr std::int64_t kOffset = 1 << 20;
  auto f = [](std::int64_t v) {
    return static_cast<std::uint64_t>(std::clamp<std::int64_t>(v + kOffset, 0, (1 << 21) - 1));
  };
  return (f(k.x) << 42) | (f(k.y) << 21) | f(k.z);
}

CellKey cell_of(const Eigen::Vector3f& p, double cell_m) {
  return {static_cast<std::int64_t>(std::floor(p.x() / cell_m)),
          static_cast<std::int64_t>(std::floor(p.y() / cell_m)),
          static_cast<std::int64_t>(std::floor(p.z() / cell_m))};
}

}  // namespace

Eigen::Matrix3Xf sample_fixed_count(const float* xyz, size_t n, int stride, int count, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<size_t> pick;
  pick.reserve(static_cast<size_t>(count));
  if (n >= static_cast<size_t>(count)) {
    std::vector<size_t> all(n);
    std::iota(all.begin(), all.end(), size_t{0});
    // Partial Fisher-Yates: the first `count` entries are a uniform random subset.
    for (size_t i = 0; i < static_cast<size_t>(count); ++i) {
      std::uniform_int_distribution<size_t> d(i, n - 1);
      std::swap(all[i], all[d(rng)]);
    }
    pick.assign(all.begin(), all.begin() + count);
  } else {
    for (size_t i = 0; i < n; ++i) pick.push_back(i);
    std::uniform_int_distribution<size_t> d(0, n - 1);
    while (pick.size() < static_cast<size_t>(count)) pick.push_back(d(rng));
  }
  Eigen::Matrix3Xf out(3, count);
  for (int i = 0; i < count; ++i) {
    const float* p = xyz + pick[static_cast<size_t>(i)] * static_cast<size_t>(stride);
    out.col(i) << p[0], p[1], p[2];
  }
  return out;
}

GridSubsampling grid_subsample(const Eigen::Matrix3Xf& points, double cell_m) {
  GridSubsampling out;
  std::unordered_map<std::uint64_t, int> index;
  index.reserve(static_cast<size_t>(points.cols()));
  std::vector<Eigen::Vector3d> sum;
  std::vector<int> n;
  out.cell_of_point.resize(static_cast<size_t>(points.cols()));
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    const Eigen::Vector3f p = points.col(i);
    auto [it, inserted] = index.try_emplace(pack(cell_of(p, cell_m)), static_cast<int>(sum.size()));
    if (inserted) {
      sum.emplace_back(Eigen::Vector3d::Zero());
      n.push_back(0);
    }
    sum[static_cast<size_t>(it->second)] += p.cast<double>();
    ++n[static_cast<size_t>(it->second)];
    out.cell_of_point[static_cast<size_t>(i)] = it->second;
  }
  out.centroids.resize(3, static_cast<Eigen::Index>(sum.size()));
  for (size_t c = 0; c < sum.size(); ++c)
    out.centroids.col(static_cast<Eigen::Index>(c)) = (sum[c] / n[c]).cast<float>();
  return out;
}

std::vector<int> radius_neighbors(const Eigen::Matrix3Xf& queries, const Eigen::Matrix3Xf& supports,
                                  double radius_m, int max_k) {
  const int pad = static_cast<int>(supports.cols());
  std::vector<int> out(static_cast<size_t>(queries.cols()) * static_cast<size_t>(max_k), pad);
  // Hash grid with cells of one radius: every neighbour of a query lies in the 27 cells around it.
  std::unordered_map<std::uint64_t, std::vector<int>> grid;
  grid.reserve(static_cast<size_t>(supports.cols()));
  for (Eigen::Index j = 0; j < supports.cols(); ++j)
    grid[pack(cell_of(supports.col(j), radius_m))].push_back(static_cast<int>(j));
  const float r2 = static_cast<float>(radius_m * radius_m);
  std::vector<std::pair<float, int>> found;
  for (Eigen::Index i = 0; i < queries.cols(); ++i) {
    const Eigen::Vector3f q = queries.col(i);
    const CellKey c = cell_of(q, radius_m);
    found.clear();
    for (std::int64_t dx = -1; dx <= 1; ++dx)
      for (std::int64_t dy = -1; dy <= 1; ++dy)
        for (std::int64_t dz = -1; dz <= 1; ++dz) {
          auto it = grid.find(pack({c.x + dx, c.y + dy, c.z + dz}));
          if (it == grid.end()) continue;
          for (int j : it->second) {
            const float d2 = (supports.col(j) - q).squaredNorm();
            if (d2 <= r2) found.emplace_back(d2, j);
          }
        }
    const size_t k = std::min(found.size(), static_cast<size_t>(max_k));
    std::partial_sort(found.begin(), found.begin() + static_cast<std::ptrdiff_t>(k), found.end());
    for (size_t m = 0; m < k; ++m)
      out[static_cast<size_t>(i) * static_cast<size_t>(max_k) + m] = found[m].second;
  }
  return out;
}

PointPyramid build_pyramid(const Eigen::Matrix3Xf& cloud, const ModelConfig& config, std::uint64_t seed) {
  PointPyramid pyr;
  pyr.max_neighbors = config.max_neighbors;
  Eigen::Matrix3Xf level0 = grid_subsample(cloud, config.point_grid_m[0]).centroids;
  if (level0.cols() > config.max_level0_points)
    level0 = sample_fixed_count(level0.data(), static_cast<size_t>(level0.cols()), 3,
                                config.max_level0_points, seed);
  pyr.levels[0].points = std::move(level0);
  for (int l = 1; l < kLevels; ++l) {
    auto sub = grid_subsample(pyr.levels[l - 1].points, config.point_grid_m[l]);
    pyr.levels[l - 1].parent = std::move(sub.cell_of_point);
    pyr.levels[l].points = std::move(sub.centroids);
  }
  for (int l = 0; l < kLevels; ++l) {
    const double r = config.conv_radius * config.point_grid_m[l];
    pyr.levels[l].conv_neighbors =
        radius_neighbors(pyr.levels[l].points, pyr.levels[l].points, r, config.max_neighbors);
    if (l > 0) {
      const double r_prev = config.conv_radius * config.point_grid_m[l - 1];
      // A coarse point is a barycentre of fine points within its cell; use at least the cell's half-diagonal.
      const double r_pool = std::max(r_prev, 0.87 * config.point_grid_m[l]);
      pyr.levels[l].pool_neighbors =
          radius_neighbors(pyr.levels[l].points, pyr.levels[l - 1].points, r_pool, config.max_neighbors);
    }
  }
  return pyr;
}

}  // namespace i2p::model
