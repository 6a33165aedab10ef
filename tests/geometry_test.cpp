#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "i2p/geometry/camera.hpp"
#include "i2p/geometry/metrics.hpp"
#include "i2p/geometry/pose.hpp"

using i2p::geometry::PinholeCamera;
using i2p::geometry::Pose;

namespace {

std::mt19937 rng(1234);
double U(double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); }
Eigen::Vector3d random_vec(double s) { return {U(-s, s), U(-s, s), U(-s, s)}; }
Pose random_pose() { return Pose::from_axis_angle(random_vec(1.5), random_vec(10)); }
constexpr double kDeg = 180.0 / M_PI;

// KITTI cam 2 of frames 000001..000005 (P2 of the object split), image 1242x375.
const PinholeCamera kKitti{721.5377, 721.5377, 609.5593, 172.854, 1242, 375};

}  // namespace

TEST(Pose, ComposeInverseIsIdentity) {
  for (int i = 0; i < 100; ++i) {
    const Pose T = random_pose();
    EXPECT_TRUE((T * T.inverse()).is_approx(Pose::identity(), 1e-12));
    EXPECT_TRUE((T.inverse() * T).is_approx(Pose::identity(), 1e-12));
  }
}

TEST(Pose, MatrixRoundTripAndCompositionMatchesMatrices) {
  for (int i = 0; i < 100; ++i) {
    const Pose A = random_pose(), B = random_pose();
    EXPECT_TRUE(Pose::from_matrix(A.matrix()).is_approx(A, 1e-12));
    EXPECT_TRUE((A * B).matrix().isApprox(A.matrix() * B.matrix(), 1e-12));
    EXPECT_TRUE(A.inverse().matrix().isApprox(A.matrix().inverse(), 1e-12));
    const Eigen::Vector3d p = random_vec(20);
    EXPECT_TRUE((A * p).isApprox((A.matrix() * p.homogeneous()).head<3>(), 1e-12));
  }
}

TEST(Pose, AxisAngleRoundTrip) {
  for (int i = 0; i < 100; ++i) {
    Eigen::Vector3d aa = random_vec(1.0);
    aa *= U(0.01, M_PI - 0.01) / aa.norm();
    const Pose T = Pose::from_axis_angle(aa, random_vec(5));
    EXPECT_TRUE(T.axis_angle_rad().isApprox(aa, 1e-9))
        << aa.transpose() << " vs " << T.axis_angle_rad().transpose();
  }
  EXPECT_TRUE(Pose::identity().axis_angle_rad().isZero());
}

TEST(Pose, FromMatrixProjectsOntoSO3) {
  Eigen::Matrix4d M = random_pose().matrix();
  M.topLeftCorner<3, 3>() *= 1.01;  // not a rotation any more
  const Eigen::Matrix3d R = Pose::from_matrix(M).rotation();
  EXPECT_NEAR((R * R.transpose() - Eigen::Matrix3d::Identity()).norm(), 0, 1e-12);
  EXPECT_NEAR(R.determinant(), 1, 1e-12);
}

TEST(Pose, ApplyToCloudMatchesPointwise) {
  const Pose T = random_pose();
  Eigen::Matrix3Xf pts = Eigen::Matrix3Xf::Random(3, 50) * 30;
  const Eigen::Matrix3Xf out = T.apply(pts);
  for (int i = 0; i < 50; ++i)
    EXPECT_TRUE(out.col(i).cast<double>().isApprox(T * pts.col(i).cast<double>(), 1e-5));
}

TEST(Camera, ProjectUnprojectRoundTrip) {
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector2d uv(U(-0.5, kKitti.width - 0.5), U(-0.5, kKitti.height - 0.5));
    const double depth = U(0.5, 120);
    const Eigen::Vector3d p = kKitti.unproject(uv, depth);
    EXPECT_NEAR(p.z(), depth, 1e-9);
    auto back = kKitti.project(p);
    ASSERT_TRUE(back.has_value());
    EXPECT_TRUE(back->isApprox(uv, 1e-9));
  }
}

TEST(Camera, RaysFollowThePaperDefinition) {
  const Eigen::Vector2d uv(100.25, 37.5);
  const Eigen::Vector3d d = kKitti.ray_unnormalised(uv);
  EXPECT_DOUBLE_EQ(d.z(), 1.0);
  EXPECT_NEAR(d.x(), (uv.x() - kKitti.cx) / kKitti.fx, 1e-15);
  EXPECT_NEAR(d.y(), (uv.y() - kKitti.cy) / kKitti.fy, 1e-15);
  EXPECT_NEAR(kKitti.ray_unit(uv).norm(), 1.0, 1e-15);
  EXPECT_TRUE(kKitti.ray_unit(uv).isApprox(d.normalized()));
  // The grid versions index pixels row-major.
  const PinholeCamera small = kKitti.scaled_to(64, 20);
  const Eigen::Matrix3Xf rays = small.rays_unnormalised();
  ASSERT_EQ(rays.cols(), 64 * 20);
  EXPECT_TRUE(rays.col(7 * 64 + 11).cast<double>().isApprox(small.ray_unnormalised({11, 7}), 1e-6));
  EXPECT_NEAR(small.rays_unit().col(5).norm(), 1.0f, 1e-6f);
}

TEST(Camera, ScalingFollowsThePaper) {
  const PinholeCamera s = kKitti.scaled_to(128, 40);
  EXPECT_DOUBLE_EQ(s.fx, kKitti.fx * 128.0 / 1242.0);
  EXPECT_DOUBLE_EQ(s.fy, kKitti.fy * 40.0 / 375.0);
  EXPECT_DOUBLE_EQ(s.cx, kKitti.cx * 128.0 / 1242.0);
  EXPECT_DOUBLE_EQ(s.cy, kKitti.cy * 40.0 / 375.0);
  EXPECT_EQ(s.width, 128);
  EXPECT_EQ(s.height, 40);
}

// Resizing and cropping K must be the same as projecting with the original K and transforming the pixel.
TEST(Camera, ResizeThenCropOfKEqualsTransformedProjection) {
  const int w = 621, h = 188, x0 = 54, y0 = 14;
  const PinholeCamera k2 = kKitti.scaled_to(w, h).cropped(x0, y0, 512, 160);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector3d p(U(-20, 20), U(-3, 3), U(1, 80));
    const Eigen::Vector2d direct = k2.project_unbounded(p);
    const Eigen::Vector2d via =
        kKitti.scale_pixel(kKitti.project_unbounded(p), w, h) - Eigen::Vector2d(x0, y0);
    EXPECT_TRUE(direct.isApprox(via, 1e-9));
  }
}

TEST(Camera, ProjectionValidityMask) {
  Eigen::Matrix3Xf pts(3, 5);
  pts.col(0) << 0, 0, 10;     // centre, in front
  pts.col(1) << 0, 0, -10;    // behind
  pts.col(2) << 1000, 0, 10;  // far right, outside
  pts.col(3) << 0, 0, 0.05f;  // too close (below min depth)
  pts.col(4) << -5, -1, 20;   // inside
  const auto proj = i2p::geometry::project_points(kKitti, pts, 0.1);
  EXPECT_EQ(proj.valid, (std::vector<bool>{true, false, false, false, true}));
  EXPECT_EQ(proj.count_valid(), 2);
  EXPECT_FALSE(kKitti.project({0, 0, -1}).has_value());
  EXPECT_TRUE(kKitti.inside({-0.5, -0.5}));
  EXPECT_FALSE(kKitti.inside({kKitti.width - 0.5, 10}));
}

// Reference values from scipy 1.10: Rotation.from_rotvec(v).as_euler('xzy', degrees=True).
TEST(Metrics, EulerXzyMatchesScipy) {
  struct Case {
    Eigen::Vector3d rotvec, euler_deg;
  };
  const Case cases[] = {
      {{0.3, -0.2, 0.1}, {17.6761321492, 3.900920339, -12.162193921}},
      {{1.2, 0.4, -2.0}, {137.9659677364, -26.3929096741, 107.776801678}},
      {{0.0, 0.0, 2.5}, {-180.0, 36.7605512173, 180.0}},
      {{-0.5, 1.4, 0.7}, {-44.4508943056, 8.4464776416, 88.4370379205}},
  };
  for (const auto& c : cases) {
    const Eigen::Vector3d e =
        i2p::geometry::euler_xzy_extrinsic_rad(Pose::from_axis_angle(c.rotvec, {}).rotation()) * kDeg;
    // +-180 may come out with either sign; the metric uses absolute values.
    EXPECT_TRUE(e.cwiseAbs().isApprox(c.euler_deg.cwiseAbs(), 1e-8)) << e.transpose();
  }
}

TEST(Metrics, EulerRoundTripAndGimbalLock) {
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector3d abc(U(-3.1, 3.1), U(-1.5, 1.5), U(-3.1, 3.1));
    const Eigen::Matrix3d R = i2p::geometry::rotation_from_euler_xzy_extrinsic(abc);
    EXPECT_TRUE(i2p::geometry::euler_xzy_extrinsic_rad(R).isApprox(abc, 1e-8));
  }
  const Eigen::Matrix3d lock = i2p::geometry::rotation_from_euler_xzy_extrinsic({0.4, M_PI / 2, 0.3});
  const Eigen::Vector3d e = i2p::geometry::euler_xzy_extrinsic_rad(lock);
  EXPECT_DOUBLE_EQ(e.z(), 0.0);
  EXPECT_TRUE(i2p::geometry::rotation_from_euler_xzy_extrinsic(e).isApprox(lock, 1e-9));
}

TEST(Metrics, KnownErrors) {
  const Pose gt = random_pose();
  // Pure yaw error of 3 degrees: RRE = geodesic = 3, RTE = 0.
  const Pose pred = gt * Pose::from_yaw_y(3.0 / kDeg, {}).inverse();
  auto e = i2p::geometry::pose_error(pred, gt);
  EXPECT_NEAR(e.rre_deg, 3.0, 1e-9);
  EXPECT_NEAR(e.rre_geodesic_deg, 3.0, 1e-9);
  EXPECT_NEAR(e.rte_m, 0.0, 1e-9);
  EXPECT_TRUE(e.success);
  // A translation error of 1.9 m passes, 2.1 m fails; RRE of 5.5 deg fails.
  const Pose off19 = gt * Pose::from_translation({1.9, 0, 0}).inverse();
  EXPECT_NEAR(i2p::geometry::pose_error(off19, gt).rte_m, 1.9, 1e-9);
  EXPECT_TRUE(i2p::geometry::pose_error(off19, gt).success);
  EXPECT_FALSE(i2p::geometry::pose_error(gt * Pose::from_translation({0, 2.1, 0}), gt).success);
  EXPECT_FALSE(i2p::geometry::pose_error(gt * Pose::from_yaw_y(5.5 / kDeg, {}), gt).success);
  // Euler sum exceeds the geodesic angle for a rotation about a non-principal axis.
  const Pose tilt = gt * Pose::from_axis_angle(Eigen::Vector3d(1, 1, 0).normalized() * 4.0 / kDeg, {});
  e = i2p::geometry::pose_error(tilt, gt);
  EXPECT_NEAR(e.rre_geodesic_deg, 4.0, 1e-9);
  EXPECT_GT(e.rre_deg, 5.0);
  EXPECT_FALSE(e.success);
}

TEST(Metrics, InvarianceAndSymmetry) {
  for (int i = 0; i < 100; ++i) {
    const Pose pred = random_pose(), gt = random_pose(), A = random_pose();
    const auto e = i2p::geometry::pose_error(pred, gt);
    // Changing the camera frame of both poses (A * T) leaves inv(T_pred) * T_gt unchanged.
    const auto ea = i2p::geometry::pose_error(A * pred, A * gt);
    EXPECT_NEAR(e.rte_m, ea.rte_m, 1e-9);
    EXPECT_NEAR(e.rre_deg, ea.rre_deg, 1e-7);
    // The geodesic angle is symmetric in its arguments; RTE is the norm of the translation of the difference.
    EXPECT_NEAR(e.rre_geodesic_deg, i2p::geometry::pose_error(gt, pred).rre_geodesic_deg, 1e-7);
    EXPECT_NEAR(e.rte_m, (pred.inverse() * gt).translation_m().norm(), 1e-9);
    EXPECT_NEAR(i2p::geometry::pose_error(gt, gt).rte_m + i2p::geometry::pose_error(gt, gt).rre_deg, 0, 1e-9);
  }
}

TEST(Metrics, SummaryIsMeanAndPopulationStd) {
  const auto ms = i2p::geometry::mean_std({1, 2, 3, 4});
  EXPECT_DOUBLE_EQ(ms.mean, 2.5);
  EXPECT_DOUBLE_EQ(ms.std, std::sqrt(1.25));  // numpy's np.std (ddof = 0)
  std::vector<i2p::geometry::PoseError> errs(4);
  errs[0] = {0.1, 1, 1, true};
  errs[1] = {3.0, 1, 1, false};
  errs[2] = {0.2, 2, 2, true};
  errs[3] = {0.3, 9, 8, false};
  const auto s = i2p::geometry::summarize(errs);
  EXPECT_EQ(s.n, 4);
  EXPECT_DOUBLE_EQ(s.acc_percent, 50.0);
  EXPECT_DOUBLE_EQ(s.rte_m.mean, 0.9);
  EXPECT_DOUBLE_EQ(s.rre_deg.mean, 3.25);
}
