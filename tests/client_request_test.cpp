// `i2p-client register --image/--cloud`: the request built from files on disk, read back through the
// server's own decoders (the client must send what the files say, in the frame they say).
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "i2p/api/convert.hpp"
#include "i2p/api/limits.hpp"
#include "i2p/client/request_files.hpp"
#include "i2p/data/kitti.hpp"

namespace {

using namespace i2p;
namespace fs = std::filesystem;

// A scratch directory with an image, a KITTI .bin and a PCD of the same cloud, and a calibration file.
class FileRequest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("i2p_client_request_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
    data::ImageRgb8 image;
    image.width = 64;
    image.height = 24;
    image.rgb.assign(static_cast<size_t>(image.width * image.height * 3), 0);
    for (size_t i = 0; i < image.rgb.size(); ++i) image.rgb[i] = static_cast<std::uint8_t>(i * 7);
    ASSERT_TRUE(data::write_png(path("image.png"), image).ok());
    cloud_.xyz_m.resize(3, 200);
    cloud_.intensity.resize(200);
    std::ofstream bin(path("cloud.bin"), std::ios::binary);
    std::ofstream pcd(path("cloud.pcd"));
    pcd << "VERSION .7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 200\n"
           "HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 200\nDATA ascii\n";
    for (int i = 0; i < 200; ++i) {
      const float f = static_cast<float>(i);
      const float p[4] = {5.0f + 0.25f * f, -3.0f + 0.03f * f, -1.5f + 0.01f * static_cast<float>(i % 17),
                          0.005f * f};
      cloud_.xyz_m.col(i) << p[0], p[1], p[2];
      cloud_.intensity[i] = p[3];
      bin.write(reinterpret_cast<const char*>(p), sizeof p);
      pcd << p[0] << " " << p[1] << " " << p[2] << " " << p[3] << "\n";
    }
    // An object calibration in the devkit's layout (values of the order of KITTI's).
    std::ofstream calib(path("calib.txt"));
    const char* p = "721.5 0 609.5 44.9 0 721.5 172.9 0.2 0 0 1 0.003";
    calib << "P0: 721.5 0 609.5 0 0 721.5 172.9 0 0 0 1 0\nP1: " << p << "\nP2: " << p << "\nP3: " << p
          << "\nR0_rect: 0.9999 0.0098 -0.0074 -0.0099 0.9999 -0.0043 0.0074 0.0044 1.0\n"
          << "Tr_velo_to_cam: 0.0075 -1 -0.0006 -0.004 0.0148 0.0007 -0.9999 -0.076 0.9999 0.0075 0.0148 "
             "-0.27\n"
          << "Tr_imu_to_velo: 1 0 0 -0.8 0 1 0 0.3 0 0 1 -0.9\n";
  }
  void TearDown() override { fs::remove_all(dir_); }

 public:
  std::string path(const std::string& name) const { return (dir_ / name).string(); }

 protected:
  client::FileRequestArgs args() const {
    client::FileRequestArgs a;
    a.image = path("image.png");
    a.cloud = path("cloud.bin");
    a.intrinsics = "100,110,32.5,12.25";
    return a;
  }
  // The cloud as the server decodes it.
  static data::PointCloud sent_cloud(const v1::RegisterRequest& r) {
    api::RequestLimits limits;
    limits.min_cloud_points = 1;
    limits.min_cloud_extent_m = 0;
    auto c = api::decode_cloud(r.cloud(), limits);
    EXPECT_TRUE(c.ok()) << (c.ok() ? "" : c.error().message);
    return c.ok() ? *c : data::PointCloud{};
  }

  fs::path dir_;
  data::PointCloud cloud_;
};

TEST_F(FileRequest, SendsTheFilesInCameraAxesUnchanged) {
  for (const char* cloud : {"cloud.bin", "cloud.pcd"}) {
    auto a = args();
    a.cloud = path(cloud);
    auto r = client::request_from_files(a);
    ASSERT_TRUE(r.ok()) << r.error().message;
    EXPECT_DOUBLE_EQ(r->request.intrinsics().fx(), 100);
    EXPECT_DOUBLE_EQ(r->request.intrinsics().fy(), 110);
    EXPECT_DOUBLE_EQ(r->request.intrinsics().cx(), 32.5);
    EXPECT_DOUBLE_EQ(r->request.intrinsics().cy(), 12.25);
    EXPECT_EQ(r->image.width, 64);
    EXPECT_TRUE(r->T_sent_file.matrix().isIdentity(0));
    const auto sent = sent_cloud(r->request);
    ASSERT_EQ(sent.size(), cloud_.size()) << cloud;
    EXPECT_LT((sent.xyz_m - cloud_.xyz_m).cwiseAbs().maxCoeff(), 1e-4f) << cloud;
    EXPECT_FALSE(r->request.has_scanner_origin_cam_m());
    EXPECT_FALSE(r->request.has_scanner_top_elevation_deg());
    EXPECT_FALSE(r->request.has_depth_prior());
  }
}

TEST_F(FileRequest, LidarAxesAreTurnedIntoCameraAxesAndBackIntoTheFilesFrame) {
  auto a = args();
  a.cloud_axes = "lidar";
  auto r = client::request_from_files(a);
  ASSERT_TRUE(r.ok()) << r.error().message;
  const auto sent = sent_cloud(r->request);
  ASSERT_EQ(sent.size(), cloud_.size());
  for (Eigen::Index i = 0; i < sent.size(); ++i) {
    // lidar x forward, y left, z up -> camera z forward, x right (= -y), y down (= -z)
    EXPECT_NEAR(sent.xyz_m(0, i), -cloud_.xyz_m(1, i), 1e-4);
    EXPECT_NEAR(sent.xyz_m(1, i), -cloud_.xyz_m(2, i), 1e-4);
    EXPECT_NEAR(sent.xyz_m(2, i), cloud_.xyz_m(0, i), 1e-4);
  }
  // A pose against the sent cloud, composed with T_sent_file, maps the file's points where the sent pose
  // maps the sent points.
  const geometry::Pose T_cam_sent(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()).toRotationMatrix(),
                                  Eigen::Vector3d(0.5, -0.2, 3.0));
  const Eigen::Matrix3Xf a_pts = T_cam_sent.apply(sent.xyz_m);
  const Eigen::Matrix3Xf b_pts = (T_cam_sent * r->T_sent_file).apply(cloud_.xyz_m);
  EXPECT_LT((a_pts - b_pts).cwiseAbs().maxCoeff(), 1e-3f);
}

TEST_F(FileRequest, TheCalibrationGivesTheIntrinsicsAndTheScannerOrigin) {
  auto a = args();
  a.intrinsics.clear();
  a.calib = path("calib.txt");
  a.scanner_origin = "calib";
  a.scanner_top_deg = 2.0;
  auto r = client::request_from_files(a);
  ASSERT_TRUE(r.ok()) << r.error().message;
  std::ifstream in(a.calib);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  auto cal = data::parse_object_calibration(text, a.calib);
  ASSERT_TRUE(cal.ok());
  EXPECT_DOUBLE_EQ(r->request.intrinsics().fx(), 721.5);
  EXPECT_DOUBLE_EQ(r->request.intrinsics().cx(), 609.5);
  auto origin = api::from_proto(r->request.scanner_origin_cam_m(), "scanner_origin_cam_m", 10.0);
  ASSERT_TRUE(origin.ok());
  EXPECT_TRUE(origin->isApprox(cal->T_cam2_velo.translation_m(), 1e-12));
  EXPECT_GT(origin->norm(), 0.1);  // the rig's offset, not zero
  EXPECT_DOUBLE_EQ(r->request.scanner_top_elevation_deg(), 2.0);

  a.calib.clear();
  a.intrinsics = "100,110,32.5,12.25";
  a.scanner_origin = "0.06,-0.08,-0.27";
  r = client::request_from_files(a);
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_DOUBLE_EQ(r->request.scanner_origin_cam_m().z(), -0.27);
}

TEST_F(FileRequest, TheNpyPriorIsSentAsItsBytes) {
  {
    std::ofstream(path("d.npy"), std::ios::binary) << "depth-bytes";
    std::ofstream(path("c.npy"), std::ios::binary) << "confidence-bytes";
  }
  auto a = args();
  a.depth = path("d.npy");
  a.confidence = path("c.npy");
  a.confidence_kind = "confidence";
  auto r = client::request_from_files(a);
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->request.depth_prior().depth_m().npy(), "depth-bytes");
  EXPECT_EQ(r->request.depth_prior().confidence().npy(), "confidence-bytes");
  EXPECT_EQ(r->request.depth_prior().confidence_kind(), v1::CONFIDENCE_KIND_NORMALIZED_CONFIDENCE);
}

TEST_F(FileRequest, EachMalformedArgumentIsAnErrorNamingItsFlag) {
  struct Case {
    const char* flag;
    void (*edit)(client::FileRequestArgs&, const FileRequest&);
  };
  const Case cases[] = {
      {"--intrinsics", [](auto& a, auto&) { a.intrinsics = "100,110,32.5"; }},
      {"--intrinsics", [](auto& a, auto&) { a.intrinsics = "100,110,32.5,12,7"; }},
      {"--calib or --intrinsics", [](auto& a, auto&) { a.intrinsics.clear(); }},
      {"--calib", [](auto& a, auto& t) { a.calib = t.path("missing.txt"); }},
      {"--calib", [](auto& a, auto& t) { a.calib = t.path(""); }},  // a directory
      {"--scanner-origin calib needs --calib", [](auto& a, auto&) { a.scanner_origin = "calib"; }},
      {"--scanner-origin", [](auto& a, auto&) { a.scanner_origin = "1,2"; }},
      {"--scanner-origin", [](auto& a, auto&) { a.scanner_origin = "1,2,3x"; }},
      {"--cloud", [](auto& a, auto&) { a.cloud.clear(); }},
      {"--cloud", [](auto& a, auto& t) { a.cloud = t.path("missing.bin"); }},
      {"--cloud-axes", [](auto& a, auto&) { a.cloud_axes = "enu"; }},
      {"--confidence", [](auto& a, auto& t) { a.depth = t.path("image.png"); }},
      {"--depth",
       [](auto& a, auto& t) {
         a.depth = t.path("missing.npy");
         a.confidence = t.path("image.png");
       }},
  };
  for (const auto& c : cases) {
    auto a = args();
    c.edit(a, *this);
    auto r = client::request_from_files(a);
    ASSERT_FALSE(r.ok()) << c.flag;
    EXPECT_NE(r.error().message.find(c.flag), std::string::npos) << c.flag << ": " << r.error().message;
  }
}

}  // namespace
