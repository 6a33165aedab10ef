#include "i2p/solvers/point_index.hpp"

#include <nanoflann.hpp>

namespace i2p::solvers {

namespace {
struct CloudAdaptor {
  const Eigen::Matrix3Xf& pts;
  size_t kdtree_get_point_count() const { return static_cast<size_t>(pts.cols()); }
  float kdtree_get_pt(size_t i, size_t dim) const {
    return pts(static_cast<Eigen::Index>(dim), static_cast<Eigen::Index>(i));
  }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;
  }
};
using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, CloudAdaptor>,
                                                 CloudAdaptor, 3, int>;

// A nanoflann result set that ends the search at the first point closer than the radius.
struct FirstWithin {
  float radius_d2;
  bool found = false;
  float worstDist() const { return radius_d2; }
  bool full() const { return found; }
  bool addPoint(float, int) {
    found = true;
    return false;  // stop searching
  }
};

// Squared distance of point i from q, summed as nanoflann's L2_Simple_Adaptor sums it (so that a seed and the
// tree's own candidates compare exactly).
float distance_d2(const Eigen::Matrix3Xf& pts, int i, const Eigen::Vector3f& q) {
  float d2 = 0;
  for (int k = 0; k < 3; ++k) {
    const float d = q[k] - pts(k, i);
    d2 += d * d;
  }
  return d2;
}
}  // namespace

struct PointIndex::Impl {
  explicit Impl(const Eigen::Matrix3Xf& p)
      : adaptor{p}, tree(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(24)) {
    tree.buildIndex();
  }
  CloudAdaptor adaptor;
  Tree tree;
};

PointIndex::PointIndex(const Eigen::Matrix3Xf& points)
    : points_(points), impl_(std::make_unique<Impl>(points)) {}
PointIndex::~PointIndex() = default;

std::pair<int, float> PointIndex::nearest(const Eigen::Vector3f& q) const {
  if (points_.cols() == 0) return {-1, 0.0f};
  int idx = -1;
  float d2 = 0;
  impl_->tree.knnSearch(q.data(), 1, &idx, &d2);
  return {idx, d2};
}

std::pair<int, float> PointIndex::nearest(const Eigen::Vector3f& q, float max_d2) const {
  if (points_.cols() == 0) return {-1, max_d2};
  int idx = -1;
  float d2 = 0;
  nanoflann::KNNResultSet<float, int> result(1);
  result.init(&idx, &d2);
  d2 = max_d2;  // the result set's worst distance: only closer points are visited and kept
  impl_->tree.findNeighbors(result, q.data(), nanoflann::SearchParams());
  if (result.size() == 0) return {-1, max_d2};
  return {idx, d2};
}

std::pair<int, float> PointIndex::nearest(const Eigen::Vector3f& q, float max_d2, int seed) const {
  if (seed < 0 || seed >= points_.cols()) return nearest(q, max_d2);
  const float seed_d2 = distance_d2(points_, seed, q);
  if (!(seed_d2 < max_d2)) return nearest(q, max_d2);
  int idx = seed;
  float d2 = seed_d2;
  nanoflann::KNNResultSet<float, int> result(1);
  result.init(&idx, &d2);
  result.addPoint(seed_d2, seed);  // the bound: only points closer than the seed are visited and kept
  impl_->tree.findNeighbors(result, q.data(), nanoflann::SearchParams());
  return {idx, d2};
}

bool PointIndex::any_within(const Eigen::Vector3f& q, float max_d2, int seed) const {
  if (points_.cols() == 0) return false;
  if (seed >= 0 && seed < points_.cols() && distance_d2(points_, seed, q) < max_d2) return true;
  FirstWithin result{max_d2};
  impl_->tree.findNeighbors(result, q.data(), nanoflann::SearchParams());
  return result.found;
}

std::vector<int> PointIndex::nearest_k(const Eigen::Vector3f& q, int k) const {
  std::vector<int> idx(static_cast<size_t>(k));
  std::vector<float> d2(static_cast<size_t>(k));
  const size_t found = impl_->tree.knnSearch(q.data(), static_cast<size_t>(k), idx.data(), d2.data());
  idx.resize(found);
  return idx;
}

}  // namespace i2p::solvers
