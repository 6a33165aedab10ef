#include "i2p/engines/pcl_fpfh_engine.hpp"

#include <pcl/features/fpfh.h>
#include <pcl/features/normal_3d.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_types.h>
#include <pcl/registration/gicp.h>
#include <pcl/registration/sample_consensus_prerejective.h>
#include <pcl/search/kdtree.h>

#include <chrono>
#include <cstdlib>
#include <mutex>

namespace i2p::engines {

namespace {

using Cloud = pcl::PointCloud<pcl::PointXYZ>;
using Clock = std::chrono::steady_clock;

// PCL's SampleConsensusPrerejective draws its samples from the C library's rand(), one stream shared by the
// process: unseeded, an input's result depended on what ran before it and on other lanes. Each consensus
// run reseeds it under this lock, so a result depends on its input alone (the runs of several lanes take
// turns; pcl-fpfh is the baseline, not the served engine).
std::mutex& consensus_mutex() {
  static std::mutex m;
  return m;
}
constexpr unsigned kConsensusSeed =
    1;  // the C library's initial state: a fresh process's first run is as before
double us_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
}

// Points within radius_m of the origin and at least min_height_m above the ground (the ground is flat
// everywhere: FPFH cannot tell one patch of it from another, and consensus would align ground to ground).
Cloud::Ptr to_pcl(const Eigen::Matrix3Xf& pts, double radius_m, double min_height_m) {
  const double ground = ground_height_y(pts);
  Cloud::Ptr c(new Cloud);
  c->reserve(static_cast<size_t>(pts.cols()));
  for (Eigen::Index i = 0; i < pts.cols(); ++i)
    if (pts.col(i).norm() <= radius_m && ground - pts(1, i) >= min_height_m)
      c->push_back(pcl::PointXYZ(pts(0, i), pts(1, i), pts(2, i)));
  return c;
}

Cloud::Ptr voxelise(const Cloud::Ptr& in, double voxel_m) {
  Cloud::Ptr out(new Cloud);
  pcl::VoxelGrid<pcl::PointXYZ> grid;
  grid.setInputCloud(in);
  const auto v = static_cast<float>(voxel_m);
  grid.setLeafSize(v, v, v);
  grid.filter(*out);
  return out;
}

pcl::PointCloud<pcl::FPFHSignature33>::Ptr features(const Cloud::Ptr& c, const PclFpfhSettings& s) {
  pcl::search::KdTree<pcl::PointXYZ>::Ptr tree(new pcl::search::KdTree<pcl::PointXYZ>);
  pcl::PointCloud<pcl::Normal>::Ptr normals(new pcl::PointCloud<pcl::Normal>);
  pcl::NormalEstimation<pcl::PointXYZ, pcl::Normal> ne;
  ne.setInputCloud(c);
  ne.setSearchMethod(tree);
  ne.setRadiusSearch(s.normal_radius_m);
  ne.compute(*normals);
  pcl::PointCloud<pcl::FPFHSignature33>::Ptr f(new pcl::PointCloud<pcl::FPFHSignature33>);
  pcl::FPFHEstimation<pcl::PointXYZ, pcl::Normal, pcl::FPFHSignature33> fe;
  fe.setInputCloud(c);
  fe.setInputNormals(normals);
  fe.setSearchMethod(tree);
  fe.setRadiusSearch(s.feature_radius_m);
  fe.compute(*f);
  return f;
}

class PclFpfhEngine final : public SequentialEngine {
 public:
  explicit PclFpfhEngine(PclFpfhSettings s) : s_(s) {}
  std::string name() const override { return "pcl-fpfh"; }

 private:
  RegistrationResult register_one(const data::RegistrationInput& in) const override {
    RegistrationResult res;
    if (res.status = require_prior(in, name()); !res.status.ok()) return res;
    auto t0 = Clock::now();
    const LiftedSurface surf = lift_surface(in, s_.lift);
    const Cloud::Ptr src = voxelise(to_pcl(surf.points, 1e9, s_.min_height_m), s_.voxel_m);  // camera frame
    const Cloud::Ptr tgt =
        voxelise(to_pcl(in.cloud.xyz_m, s_.cloud_radius_m, s_.min_height_m), s_.voxel_m);  // cloud frame
    res.stages.push_back({"lift_voxelise", us_since(t0)});
    if (src->size() < 50 || tgt->size() < 50) return res;
    t0 = Clock::now();
    const auto src_f = features(src, s_), tgt_f = features(tgt, s_);
    res.stages.push_back({"features", us_since(t0)});

    t0 = Clock::now();
    pcl::SampleConsensusPrerejective<pcl::PointXYZ, pcl::PointXYZ, pcl::FPFHSignature33> sac;
    sac.setInputSource(src);
    sac.setSourceFeatures(src_f);
    sac.setInputTarget(tgt);
    sac.setTargetFeatures(tgt_f);
    sac.setMaximumIterations(s_.ransac_iterations);
    sac.setNumberOfSamples(3);
    sac.setCorrespondenceRandomness(s_.correspondence_randomness);
    sac.setSimilarityThreshold(s_.similarity_threshold);
    sac.setMaxCorrespondenceDistance(s_.max_correspondence_m);
    sac.setInlierFraction(s_.inlier_fraction);
    Cloud aligned;
    {
      std::lock_guard lock(consensus_mutex());
      std::srand(kConsensusSeed);
      sac.align(aligned);
    }
    res.stages.push_back({"consensus", us_since(t0)});
    if (!sac.hasConverged()) return res;
    const double inliers = static_cast<double>(sac.getInliers().size()) / static_cast<double>(src->size());

    t0 = Clock::now();
    pcl::GeneralizedIterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ> gicp;
    gicp.setInputSource(src);
    gicp.setInputTarget(tgt);
    gicp.setMaxCorrespondenceDistance(s_.gicp_max_correspondence_m);
    gicp.setMaximumIterations(s_.gicp_iterations);
    gicp.align(aligned, sac.getFinalTransformation());
    res.stages.push_back({"gicp", us_since(t0)});
    const Eigen::Matrix4f T_cloud_cam =
        gicp.hasConverged() ? gicp.getFinalTransformation() : sac.getFinalTransformation();
    res.T_cam_cloud = geometry::Pose::from_matrix(T_cloud_cam.cast<double>()).inverse();
    res.fitness = inliers;
    res.iterations = s_.ransac_iterations;
    res.confident = inliers >= s_.min_confident_inliers;
    return res;
  }

  PclFpfhSettings s_;
};

}  // namespace

std::unique_ptr<Engine> make_pcl_fpfh_engine(const PclFpfhSettings& settings) {
  return std::make_unique<PclFpfhEngine>(settings);
}

}  // namespace i2p::engines
