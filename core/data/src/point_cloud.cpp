#include "i2p/data/point_cloud.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <numeric>
#include <unordered_map>

namespace i2p::data {

namespace {

// True when any of the `count` float32 at p (any alignment) is not finite (exponent bits all ones).
bool any_non_finite(const unsigned char* p, size_t count) {
  std::uint32_t bad = 0;
  for (size_t i = 0; i < count; ++i) {
    std::uint32_t w;
    std::memcpy(&w, p + 4 * i, sizeof w);
    bad |= static_cast<std::uint32_t>((w & 0x7f800000u) == 0x7f800000u);
  }
  return bad != 0;
}

// The lanes of finite_box: eight points (24 floats) at a time, lane j holding axis j % 3, of `blocks` blocks
// at v (blocks >= 1): per lane the minimum, the maximum and the sum of x - x (0 for finite values, NaN
// otherwise). A plain loop the compiler vectorises; on x86-64 with GCC also cloned for AVX2 and picked at
// load time (twice the speed of the SSE2 build on a cached 40,960-point cloud), the build itself staying
// portable. Not under ThreadSanitizer: the clones' resolver runs while the program is loaded, before TSan's
// runtime is set up, and the program crashes there.
constexpr int kBoxLanes = 24;
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && !defined(__SANITIZE_THREAD__)
__attribute__((target_clones("avx2", "default")))
#endif
void box_lanes(const float* v, Eigen::Index blocks, float* lo, float* hi, float* nan_if_any) {
  float l[kBoxLanes], h[kBoxLanes], bad[kBoxLanes];
  for (int j = 0; j < kBoxLanes; ++j) {
    l[j] = h[j] = v[j];
    bad[j] = 0;
  }
  for (Eigen::Index q = 0; q < blocks; ++q) {
    const float* x = v + kBoxLanes * q;
    for (int j = 0; j < kBoxLanes; ++j) {
      l[j] = x[j] < l[j] ? x[j] : l[j];
      h[j] = x[j] > h[j] ? x[j] : h[j];
      bad[j] += x[j] - x[j];
    }
  }
  for (int j = 0; j < kBoxLanes; ++j) {
    lo[j] = l[j];
    hi[j] = h[j];
    nan_if_any[j] = bad[j];
  }
}

// One pass over n points of 3 x N column-major coordinates: their box (empty for n = 0) and whether every
// coordinate is finite. Whole blocks of eight points through box_lanes, folded per axis; the remaining points
// added one by one.
bool finite_box(const float* v, Eigen::Index n, Eigen::AlignedBox3f* box) {
  constexpr int kPoints = kBoxLanes / 3;
  box->setEmpty();
  bool finite = true;
  const Eigen::Index blocks = n / kPoints;
  if (blocks > 0) {
    float lo[kBoxLanes], hi[kBoxLanes], bad[kBoxLanes];
    box_lanes(v, blocks, lo, hi, bad);
    for (int k = 0; k < kPoints; ++k) {
      finite = finite && std::isfinite(bad[3 * k]) && std::isfinite(bad[3 * k + 1]) &&
               std::isfinite(bad[3 * k + 2]);
      box->extend(Eigen::Map<const Eigen::Vector3f>(lo + 3 * k));
      box->extend(Eigen::Map<const Eigen::Vector3f>(hi + 3 * k));
    }
  }
  for (Eigen::Index i = kPoints * blocks; i < n; ++i) {
    const Eigen::Map<const Eigen::Vector3f> p(v + 3 * i);
    finite = finite && p.allFinite();
    box->extend(p);
  }
  return finite;
}

}  // namespace

Result<PointCloud> parse_packed_float32(const void* data, size_t bytes, int floats_per_point,
                                        Eigen::AlignedBox3f* box) {
  if (floats_per_point != 3 && floats_per_point != 4)
    return invalid_argument("points: floats per point must be 3 (xyz) or 4 (xyzi), got " +
                            std::to_string(floats_per_point));
  const size_t stride = sizeof(float) * static_cast<size_t>(floats_per_point);
  if (bytes == 0) return invalid_argument("points: the point cloud is empty");
  if (bytes % stride != 0)
    return invalid_argument("points: " + std::to_string(bytes) + " bytes is not a multiple of " +
                            std::to_string(stride) + " (" + std::to_string(floats_per_point) +
                            " float32 per point)");
  const auto* p = static_cast<const unsigned char*>(data);
  const size_t n = bytes / stride;
  PointCloud cloud;
  cloud.xyz_m.resize(3, static_cast<Eigen::Index>(n));
  float* xyz = cloud.xyz_m.data();
  bool non_finite = false;
  if (floats_per_point == 3) {
    // xyz is exactly Matrix3Xf's column-major layout: one copy (little-endian hosts: x86_64, aarch64).
    std::memcpy(xyz, data, bytes);
    Eigen::AlignedBox3f b;
    non_finite = !finite_box(xyz, static_cast<Eigen::Index>(n), &b);
    if (!non_finite && box) *box = b;
  } else {
    // One pass: split off the intensity, and per point (one 4-float packet) the bounds and x - x, which is 0
    // for a finite value and NaN otherwise (so the sum says whether any value was not finite).
    cloud.intensity.resize(static_cast<Eigen::Index>(n));
    float* intensity = cloud.intensity.data();
    Eigen::Array4f lo = Eigen::Array4f::Constant(std::numeric_limits<float>::max()), hi = -lo;
    Eigen::Array4f nan_if_any = Eigen::Array4f::Zero();
    for (size_t i = 0; i < n; ++i) {
      Eigen::Array4f v;
      std::memcpy(v.data(), p + i * stride, sizeof(float) * 4);
      xyz[3 * i] = v[0];
      xyz[3 * i + 1] = v[1];
      xyz[3 * i + 2] = v[2];
      intensity[i] = v[3];
      lo = lo.min(v);
      hi = hi.max(v);
      nan_if_any += v - v;
    }
    non_finite = !nan_if_any.allFinite();
    if (!non_finite && box) *box = Eigen::AlignedBox3f(lo.head<3>().matrix(), hi.head<3>().matrix());
  }
  if (non_finite)
    for (size_t i = 0; i < n; ++i)
      if (any_non_finite(p + i * stride, static_cast<size_t>(floats_per_point)))
        return invalid_argument("points: point " + std::to_string(i) + " has a non-finite value");
  return cloud;
}

Eigen::AlignedBox3f bounding_box(const PointCloud& cloud) {
  Eigen::AlignedBox3f box;
  (void)finite_box(cloud.xyz_m.data(), cloud.size(), &box);
  return box;
}

Result<PointCloud> read_kitti_bin(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return not_found("point cloud file " + path.string() + " cannot be opened");
  std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  auto cloud = parse_packed_float32(bytes.data(), bytes.size(), 4);
  if (!cloud) return Error{cloud.error().code, path.string() + ": " + cloud.error().message};
  return cloud;
}

PointCloud voxel_downsample(const PointCloud& cloud, double voxel_m) {
  struct Acc {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    double intensity = 0;
    int count = 0;
    Eigen::Index first = 0;
  };
  const bool with_i = cloud.has_intensity();
  std::unordered_map<std::uint64_t, Acc> cells;
  cells.reserve(static_cast<size_t>(cloud.size()));
  const double inv = 1.0 / voxel_m;
  for (Eigen::Index i = 0; i < cloud.size(); ++i) {
    const Eigen::Vector3f p = cloud.xyz_m.col(i);
    // 21 bits per axis covers +-104 km at 0.1 m; cells beyond are clamped onto the grid's edge (a value
    // outside the int64 range would make the conversion undefined: found by fuzz_velodyne on a file cloud).
    auto key_of = [&](float v) {
      const double cell =
          std::clamp(std::floor(static_cast<double>(v) * inv), -double(1 << 20), double(1 << 20) - 1);
      return static_cast<std::uint64_t>(static_cast<std::int64_t>(cell) + (1 << 20)) & 0x1FFFFF;
    };
    const std::uint64_t key = (key_of(p.x()) << 42) | (key_of(p.y()) << 21) | key_of(p.z());
    auto [it, inserted] = cells.try_emplace(key);
    Acc& a = it->second;
    if (inserted) a.first = i;
    a.sum += p.cast<double>();
    if (with_i) a.intensity += cloud.intensity[i];
    ++a.count;
  }
  // Deterministic order: by first occurrence in the input.
  std::vector<const Acc*> order;
  order.reserve(cells.size());
  for (const auto& kv : cells) order.push_back(&kv.second);
  std::sort(order.begin(), order.end(), [](const Acc* a, const Acc* b) { return a->first < b->first; });
  PointCloud out;
  out.xyz_m.resize(3, static_cast<Eigen::Index>(order.size()));
  if (with_i) out.intensity.resize(static_cast<Eigen::Index>(order.size()));
  for (size_t j = 0; j < order.size(); ++j) {
    out.xyz_m.col(static_cast<Eigen::Index>(j)) = (order[j]->sum / order[j]->count).cast<float>();
    if (with_i)
      out.intensity[static_cast<Eigen::Index>(j)] = static_cast<float>(order[j]->intensity / order[j]->count);
  }
  return out;
}

PointCloud sample_points(const PointCloud& cloud, Eigen::Index n, Rng& rng) {
  const Eigen::Index m = cloud.size();
  std::vector<Eigen::Index> idx;
  idx.reserve(static_cast<size_t>(n));
  if (m >= n) {
    // Partial Fisher-Yates: the first n of a random permutation.
    std::vector<Eigen::Index> perm(static_cast<size_t>(m));
    std::iota(perm.begin(), perm.end(), 0);
    for (Eigen::Index i = 0; i < n; ++i) {
      const auto j = i + static_cast<Eigen::Index>(rng.index(static_cast<std::uint64_t>(m - i)));
      std::swap(perm[static_cast<size_t>(i)], perm[static_cast<size_t>(j)]);
      idx.push_back(perm[static_cast<size_t>(i)]);
    }
  } else {
    for (Eigen::Index i = 0; i < m; ++i) idx.push_back(i);
    while (static_cast<Eigen::Index>(idx.size()) < n)
      idx.push_back(static_cast<Eigen::Index>(rng.index(static_cast<std::uint64_t>(m))));
  }
  PointCloud out;
  out.xyz_m.resize(3, n);
  if (cloud.has_intensity()) out.intensity.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    out.xyz_m.col(i) = cloud.xyz_m.col(idx[static_cast<size_t>(i)]);
    if (cloud.has_intensity()) out.intensity[i] = cloud.intensity[idx[static_cast<size_t>(i)]];
  }
  return out;
}

}  // namespace i2p::data
