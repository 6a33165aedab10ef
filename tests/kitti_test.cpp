#include "i2p/data/kitti.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "i2p/data/protocol.hpp"
#include "test_support.hpp"

using namespace i2p::data;
using i2p::geometry::Pose;
namespace fs = std::filesystem;

namespace {

const std::vector<std::string> kFrames = {"000000", "000001", "000003", "000005"};

KittiFrameRef object_ref(const std::string& id) {
  auto ds = KittiDataset::open(i2p::test::kitti_root());
  EXPECT_TRUE(ds.ok());
  for (const auto& f : ds->frames())
    if (f.id == id) return f;
  ADD_FAILURE() << "no frame " << id;
  return {};
}

// An independent reading of one calibration line (the test must not trust the library's parser).
std::vector<double> calib_values(const fs::path& file, const std::string& key) {
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(key + ":", 0) != 0) continue;
    std::istringstream ls(line.substr(key.size() + 1));
    std::vector<double> v;
    double x;
    while (ls >> x) v.push_back(x);
    return v;
  }
  return {};
}

// Levinson & Thrun's calibration objective, simplified: LiDAR depth discontinuities (neighbours along a scan
// ring whose ranges differ by more than 1 m; the nearer point marks the occluding edge) projected into the
// image should land on strong image gradients. Returns the mean blurred gradient magnitude under them.
double edge_alignment_score(const KittiFrame& f, const Pose& T_cam_velo) {
  const cv::Mat rgb(f.image.height, f.image.width, CV_8UC3, const_cast<std::uint8_t*>(f.image.rgb.data()));
  cv::Mat grey, gx, gy, mag;
  cv::cvtColor(rgb, grey, cv::COLOR_RGB2GRAY);
  grey.convertTo(grey, CV_32F);
  cv::Sobel(grey, gx, CV_32F, 1, 0);
  cv::Sobel(grey, gy, CV_32F, 0, 1);
  cv::magnitude(gx, gy, mag);
  cv::GaussianBlur(mag, mag, cv::Size(0, 0), 1.5);
  const Eigen::Matrix3Xf cam = T_cam_velo.apply(f.cloud_velo.xyz_m);
  double sum = 0;
  int n = 0;
  for (Eigen::Index i = 0; i + 1 < cam.cols(); ++i) {
    const float ri = f.cloud_velo.xyz_m.col(i).norm(), rj = f.cloud_velo.xyz_m.col(i + 1).norm();
    const Eigen::Vector3f a = f.cloud_velo.xyz_m.col(i), b = f.cloud_velo.xyz_m.col(i + 1);
    const float dazimuth =
        std::abs(std::remainder(std::atan2(a.y(), a.x()) - std::atan2(b.y(), b.x()), 2.0f * float(M_PI)));
    if (std::abs(ri - rj) < 1.0f || dazimuth > 0.02f) continue;  // no edge, or the jump to the next ring
    const Eigen::Index k = ri < rj ? i : i + 1;
    const auto uv = f.camera.project(cam.col(k).cast<double>(), 1.0);
    if (!uv) continue;
    sum += mag.at<float>(static_cast<int>(std::lround(uv->y())), static_cast<int>(std::lround(uv->x())));
    ++n;
  }
  return n > 0 ? sum / n : 0.0;
}

}  // namespace

TEST(KittiCalibration, MatchesTheDevkitProjection) {
  I2P_REQUIRE_KITTI();
  for (const auto& id : kFrames) {
    const KittiFrameRef ref = object_ref(id);
    auto frame = KittiDataset::load(ref);
    ASSERT_TRUE(frame.ok()) << frame.error().message;
    // The devkit's projection: x ~ P2 * R0_rect * Tr_velo_to_cam * X.
    const auto p2 = calib_values(ref.calib, "P2"), r0 = calib_values(ref.calib, "R0_rect"),
               tr = calib_values(ref.calib, "Tr_velo_to_cam");
    ASSERT_EQ(p2.size(), 12u);
    Eigen::Matrix<double, 3, 4> P2;
    Eigen::Matrix4d R0 = Eigen::Matrix4d::Identity(), Tr = Eigen::Matrix4d::Identity();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) {
        P2(r, c) = p2[static_cast<size_t>(r * 4 + c)];
        Tr(r, c) = tr[static_cast<size_t>(r * 4 + c)];
        if (c < 3) R0(r, c) = r0[static_cast<size_t>(r * 3 + c)];
      }
    int checked = 0;
    for (Eigen::Index i = 0; i < frame->cloud_velo.size(); i += 97) {
      const Eigen::Vector4d X = frame->cloud_velo.xyz_m.col(i).cast<double>().homogeneous();
      const Eigen::Vector3d x = P2 * R0 * Tr * X;
      if (x.z() < 1 || !frame->camera.inside({x.x() / x.z(), x.y() / x.z()})) continue;
      const Eigen::Vector3d p_cam = frame->T_cam_velo * X.head<3>();
      EXPECT_NEAR(p_cam.z(), x.z(), 0.02);  // z differs by cam 2's small z offset only (2.7 mm)
      const Eigen::Vector2d uv = frame->camera.project_unbounded(p_cam);
      ASSERT_NEAR(uv.x(), x.x() / x.z(), 1e-4) << id;  // R0 * Tr is orthonormal to ~1e-7 only
      ASSERT_NEAR(uv.y(), x.y() / x.z(), 1e-4) << id;
      ++checked;
    }
    EXPECT_GT(checked, 100);
  }
}

TEST(KittiCalibration, FramesKeepTheirOwnCalibration) {
  I2P_REQUIRE_KITTI();
  auto f0 = KittiDataset::load(object_ref("000000"));
  auto f1 = KittiDataset::load(object_ref("000001"));
  ASSERT_TRUE(f0.ok() && f1.ok());
  EXPECT_NEAR(f0->camera.fx, 707.0493, 1e-4);
  EXPECT_NEAR(f1->camera.fx, 721.5377, 1e-4);
  EXPECT_EQ(f0->image.width, 1224);
  EXPECT_EQ(f0->image.height, 370);
  EXPECT_GT(f0->cloud_velo.size(), 100000);
  EXPECT_TRUE(f0->cloud_velo.has_intensity());
  // cam 2 sits about 6 cm to the left of cam 0 (P2's fourth column).
  auto text = std::ifstream(object_ref("000001").calib);
  std::stringstream ss;
  ss << text.rdbuf();
  auto calib = parse_object_calibration(ss.str(), "000001");
  ASSERT_TRUE(calib.ok());
  EXPECT_NEAR(calib->t_cam2_cam0_m.x(), 0.06, 0.005);
  EXPECT_NEAR(calib->t_cam2_cam0_m.z(), 0.0027, 0.0005);
}

// The calibration is applied correctly when LiDAR depth edges fall on image edges better with the true
// transform than with one rotated by a few pixels' worth in any direction, or built without R0_rect.
// Measured on the four frames (mean gradient under the edges, summed over frames): true 406, +-4 px 373..385,
// +-8 px 351..368; per frame the peak is within 2 px of zero.
TEST(KittiCalibration, LidarDepthEdgesFallOnImageEdges) {
  I2P_REQUIRE_KITTI();
  std::vector<KittiFrame> frames;
  for (const auto& id : kFrames) {
    auto f = KittiDataset::load(object_ref(id));
    ASSERT_TRUE(f.ok());
    frames.push_back(std::move(*f));
  }
  // Rotating the camera by px / fx about its x (y) axis moves the image by about px pixels vertically
  // (horizontally).
  auto score_all = [&](const Eigen::Vector3d& axis, double px) {
    double total = 0;
    for (const auto& f : frames)
      total += edge_alignment_score(
          f, Pose::from_axis_angle(axis * (px / f.camera.fx), Eigen::Vector3d::Zero()) * f.T_cam_velo);
    return total;
  };
  const double truth = score_all(Eigen::Vector3d::UnitX(), 0);
  for (const Eigen::Vector3d axis : {Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY()})
    for (double px : {-4.0, 4.0}) {
      const double s = score_all(axis, px);
      EXPECT_GT(truth, 1.03 * s) << "true " << truth << " vs " << s << " rotated about " << axis.transpose()
                                 << " by " << px << " px";
    }
  for (const auto& f : frames) {
    const double t = edge_alignment_score(f, f.T_cam_velo);
    for (const Eigen::Vector3d axis : {Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY()})
      for (double px : {-8.0, 8.0}) {
        const double s = edge_alignment_score(
            f, Pose::from_axis_angle(axis * (px / f.camera.fx), Eigen::Vector3d::Zero()) * f.T_cam_velo);
        EXPECT_GT(t, 1.02 * s) << "frame " << f.id << ": true " << t << " vs " << s << " at " << px
                               << " px about " << axis.transpose();
      }
  }
  // Forgetting R0_rect (about half a degree, several pixels) must be visible too.
  double without_r0 = 0;
  for (const auto& ref_id : kFrames) {
    const KittiFrameRef ref = object_ref(ref_id);
    const auto r0 = calib_values(ref.calib, "R0_rect");
    Eigen::Matrix3d R0;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) R0(r, c) = r0[static_cast<size_t>(r * 3 + c)];
    const auto& f = frames[static_cast<size_t>(&ref_id - &kFrames[0])];
    // T_cam2_velo = T_cam2_cam0 * R0 * Tr, so dropping R0 is T_cam2_cam0 * R0^-1 * T_cam2_cam0^-1 *
    // T_cam2_velo; T_cam2_cam0 is a small translation, negligible here.
    without_r0 += edge_alignment_score(
        f, Pose(Eigen::Matrix3d(R0.transpose()), Eigen::Vector3d::Zero()) * f.T_cam_velo);
  }
  EXPECT_GT(truth, 1.03 * without_r0) << "true " << truth << " vs without R0_rect " << without_r0;
}

TEST(KittiDataset, OdometryLayoutGivesTheSameFrame) {
  I2P_REQUIRE_KITTI();
  // Build sequences/07 from object frame 000001: calib.txt with Tr = R0_rect * Tr_velo_to_cam (3x4).
  const fs::path root = fs::temp_directory_path() / "i2p_odometry_layout";
  fs::remove_all(root);
  fs::create_directories(root / "sequences" / "07" / "image_2");
  fs::create_directories(root / "sequences" / "07" / "velodyne");
  const KittiFrameRef obj = object_ref("000001");
  fs::copy_file(obj.image, root / "sequences/07/image_2/000042.png");
  fs::copy_file(obj.velodyne, root / "sequences/07/velodyne/000042.bin");
  auto object_frame = KittiDataset::load(obj);
  ASSERT_TRUE(object_frame.ok());
  const auto p2 = calib_values(obj.calib, "P2"), r0 = calib_values(obj.calib, "R0_rect"),
             tr = calib_values(obj.calib, "Tr_velo_to_cam");
  Eigen::Matrix4d R0 = Eigen::Matrix4d::Identity(), Tr = Eigen::Matrix4d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) {
      Tr(r, c) = tr[static_cast<size_t>(r * 4 + c)];
      if (c < 3) R0(r, c) = r0[static_cast<size_t>(r * 3 + c)];
    }
  const Eigen::Matrix4d T = R0 * Tr;
  {
    std::ofstream calib(root / "sequences/07/calib.txt");
    calib.precision(12);
    for (const char* key : {"P0", "P1", "P2", "P3"}) {
      calib << key << ":";
      for (double v : p2) calib << " " << v;
      calib << "\n";
    }
    calib << "Tr:";
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) calib << " " << T(r, c);
    calib << "\n";
  }
  auto ds = KittiDataset::open(root);
  ASSERT_TRUE(ds.ok()) << ds.error().message;
  EXPECT_EQ(ds->layout(), KittiLayout::kOdometry);
  ASSERT_EQ(ds->frames().size(), 1u);
  EXPECT_EQ(ds->frames()[0].id, "07/000042");
  auto odo = KittiDataset::load(ds->frames()[0]);
  ASSERT_TRUE(odo.ok()) << odo.error().message;
  EXPECT_TRUE(odo->T_cam_velo.is_approx(object_frame->T_cam_velo, 1e-9));
  EXPECT_TRUE(odo->cloud_velo.xyz_m.isApprox(object_frame->cloud_velo.xyz_m));
  EXPECT_FALSE(ds->select_sequences({"09"}).ok());
  EXPECT_TRUE(ds->select_sequences({"07"}).ok());
  fs::remove_all(root);
}

TEST(KittiDataset, ErrorsNameWhatIsMissing) {
  auto none = KittiDataset::open("/nonexistent/kitti");
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.error().code, i2p::ErrorCode::kNotFound);
  EXPECT_NE(none.error().message.find("training/image_2"), std::string::npos);
  I2P_REQUIRE_KITTI();
  auto ds = KittiDataset::open(i2p::test::kitti_root());
  ASSERT_TRUE(ds.ok());
  EXPECT_EQ(ds->frames().size(), 4u);
  auto st = ds->select({"000001", "000002"});
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.error().message.find("'000002'"), std::string::npos);
  auto bad = parse_object_calibration("P2: 1 2 3\n", "calib.txt");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("'P2' has 3 values, 12 expected"), std::string::npos);
}

TEST(KittiProtocol, FrameWithItsOwnSize) {
  I2P_REQUIRE_KITTI();
  auto f = KittiDataset::load(object_ref("000000"));
  ASSERT_TRUE(f.ok());
  const PointCloud cloud_cam{f->T_cam_velo.apply(f->cloud_velo.xyz_m), f->cloud_velo.intensity};
  const auto frame =
      make_protocol_frame(f->id, f->image, f->camera, {}, cloud_cam, ProtocolSettings::kitti());
  EXPECT_LT(frame.cloud_cam_voxelised.size(), cloud_cam.size());
  EXPECT_GT(frame.cloud_cam_voxelised.size(), 40960);  // a full scan keeps more than 40,960 voxels
  auto s = make_sample(frame, ProtocolSettings::kitti(), CropMode::kCentre, 3);
  ASSERT_TRUE(s.ok());
  // 1224x370 -> 612x185, centre crop offset (50, 12).
  EXPECT_DOUBLE_EQ(s->input.camera.cx, f->camera.cx * 612 / 1224 - 50);
  EXPECT_DOUBLE_EQ(s->input.camera.cy, f->camera.cy * 185 / 370 - 12);
}
