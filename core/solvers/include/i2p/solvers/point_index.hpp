// Nearest-neighbour index over a 3 x N float point set (nanoflann k-d tree). The points must outlive the
// index.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <vector>

namespace i2p::solvers {

class PointIndex {
 public:
  explicit PointIndex(const Eigen::Matrix3Xf& points);
  ~PointIndex();
  PointIndex(const PointIndex&) = delete;
  PointIndex& operator=(const PointIndex&) = delete;

  // Index of the nearest point and its squared distance (m^2); index -1 when the set is empty.
  std::pair<int, float> nearest(const Eigen::Vector3f& query) const;
  // The same among the points closer than sqrt(max_d2) (m), or {-1, max_d2} when there is none: the tree is
  // pruned at that radius, so gated queries (ICP correspondences) cost less than an unbounded search.
  std::pair<int, float> nearest(const Eigen::Vector3f& query, float max_d2) const;
  // The same, seeded with a point that may be the answer (the previous ICP step's match; -1: none): a seed
  // within the gate bounds the search at its distance from the start, so a query whose answer barely moved
  // visits fewer cells. The answer is the unseeded one's (of points at exactly equal distance, the seed
  // wins).
  std::pair<int, float> nearest(const Eigen::Vector3f& query, float max_d2, int seed) const;
  // Whether any point lies closer than sqrt(max_d2) (m): the search stops at the first one found, and a seed
  // (an index, or -1) that is within the radius answers without a search.
  bool any_within(const Eigen::Vector3f& query, float max_d2, int seed = -1) const;
  // Indices of the k nearest points (fewer when the set is smaller), nearest first.
  std::vector<int> nearest_k(const Eigen::Vector3f& query, int k) const;
  const Eigen::Matrix3Xf& points() const { return points_; }

 private:
  struct Impl;
  const Eigen::Matrix3Xf& points_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace i2p::solvers
