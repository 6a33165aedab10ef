#include "i2p/data/protocol.hpp"

#include <gtest/gtest.h>

#include <cmath>

using namespace i2p::data;
using i2p::geometry::PinholeCamera;

namespace {

// A 1242x375 frame with a recognisable image (colour = column index mod 256) and a cloud in front.
ProtocolFrame test_frame(int n_points = 60000, bool with_prior = true) {
  ImageRgb8 img{1242, 375, std::vector<std::uint8_t>(1242 * 375 * 3)};
  for (int r = 0; r < 375; ++r)
    for (int c = 0; c < 1242; ++c) {
      auto* p = &img.rgb[(static_cast<size_t>(r) * 1242 + c) * 3];
      p[0] = static_cast<std::uint8_t>(c % 256);
      p[1] = static_cast<std::uint8_t>(r % 256);
      p[2] = 7;
    }
  const PinholeCamera cam{721.5377, 721.5377, 609.5593, 172.854, 1242, 375};
  PointCloud cloud;
  cloud.xyz_m.resize(3, n_points);
  Rng rng(3);
  for (int i = 0; i < n_points; ++i)
    cloud.xyz_m.col(i) << static_cast<float>(rng.uniform(-40, 40)), static_cast<float>(rng.uniform(-2, 2)),
        static_cast<float>(rng.uniform(-40, 40));
  DepthPrior prior;
  if (with_prior) {
    prior.depth_m = GridF(1242, 375);
    prior.confidence = GridF(1242, 375, 1.0f);
    for (int r = 0; r < 375; ++r)
      for (int c = 0; c < 1242; ++c) prior.depth_m.at(c, r) = static_cast<float>(c);
  }
  return make_protocol_frame("f", std::move(img), cam, std::move(prior), cloud, ProtocolSettings::kitti());
}

}  // namespace

TEST(Protocol, CentreCropAndIntrinsicsAsTheBaselines) {
  const ProtocolFrame f = test_frame();
  auto s = make_sample(f, ProtocolSettings::kitti(), CropMode::kCentre, 1);
  ASSERT_TRUE(s.ok()) << s.error().message;
  const auto& in = s->input;
  EXPECT_EQ(in.image.width, 512);
  EXPECT_EQ(in.image.height, 160);
  EXPECT_EQ(in.prior.width(), 512);
  EXPECT_EQ(in.prior.height(), 160);
  EXPECT_EQ(in.cloud.size(), 40960);
  // 1242x375 -> 621x188, centre crop offset (54, 14).
  EXPECT_DOUBLE_EQ(in.camera.fx, 721.5377 * 621 / 1242);
  EXPECT_DOUBLE_EQ(in.camera.fy, 721.5377 * 188 / 375);
  EXPECT_DOUBLE_EQ(in.camera.cx, 609.5593 * 621 / 1242 - 54);
  EXPECT_DOUBLE_EQ(in.camera.cy, 172.854 * 188 / 375 - 14);
  // The prior went through the same resize and crop as the image: cropped pixel c is resized column c + 54,
  // whose centre is original column 2 (c + 54) + 0.5, so nearest takes original column 2 (c + 54) or the
  // next.
  EXPECT_NEAR(in.prior->depth_m.at(0, 0), 2 * 54 + 0.5, 0.5);
  EXPECT_NEAR(in.prior->depth_m.at(100, 50), 2 * 154 + 0.5, 0.5);
  // And the image: column c + 54 of the resized image blends original columns 2(c+54) and 2(c+54)+1.
  EXPECT_NEAR(in.image.pixel(100, 50)[0], (2 * 154) % 256 + 0.5, 1.0);
}

TEST(Protocol, PerturbationIsRecoveredByTheGroundTruth) {
  const ProtocolFrame f = test_frame();
  auto s = make_sample(f, ProtocolSettings::kitti(), CropMode::kCentre, 2);
  ASSERT_TRUE(s.ok());
  // T_gt maps the handed cloud back into the camera frame: every point must be a point of the voxelised
  // cloud.
  const Eigen::Matrix3Xf back = s->T_cam_cloud_gt.apply(s->input.cloud.xyz_m);
  for (int i = 0; i < 50; ++i) {
    const Eigen::Index j = i * 800;
    double best = 1e9;
    for (Eigen::Index k = 0; k < f.cloud_cam_voxelised.size(); ++k)
      best = std::min(best, static_cast<double>((f.cloud_cam_voxelised.xyz_m.col(k) - back.col(j)).norm()));
    EXPECT_LT(best, 1e-3);
  }
}

TEST(Protocol, PerturbationRangesAndDeterminism) {
  const auto settings = ProtocolSettings::kitti();
  double max_t = 0, max_yaw = 0;
  int negative_yaw = 0;
  for (int i = 0; i < 2000; ++i) {
    Rng rng(static_cast<std::uint64_t>(i));
    const auto P = random_perturbation(settings, rng);
    EXPECT_DOUBLE_EQ(P.translation_m().y(), 0.0);
    max_t = std::max({max_t, std::abs(P.translation_m().x()), std::abs(P.translation_m().z())});
    const Eigen::Vector3d aa = P.axis_angle_rad();
    EXPECT_NEAR(std::abs(aa.normalized().y()), 1.0, 1e-9);  // a rotation about y only
    max_yaw = std::max(max_yaw, aa.norm());
    negative_yaw += aa.y() < 0 ? 1 : 0;
  }
  EXPECT_LE(max_t, 10.0);
  EXPECT_GT(max_t, 9.9);
  EXPECT_GT(max_yaw, M_PI * 0.99);
  EXPECT_NEAR(negative_yaw / 2000.0, 0.5, 0.05);

  const ProtocolFrame f = test_frame();
  auto a = make_sample(f, settings, CropMode::kRandom, 11),
       b = make_sample(f, settings, CropMode::kRandom, 11),
       c = make_sample(f, settings, CropMode::kRandom, 12);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  EXPECT_TRUE(a->input.cloud.xyz_m.isApprox(b->input.cloud.xyz_m));
  EXPECT_TRUE(a->T_cam_cloud_gt.is_approx(b->T_cam_cloud_gt));
  EXPECT_DOUBLE_EQ(a->input.camera.cx, b->input.camera.cx);
  EXPECT_FALSE(a->T_cam_cloud_gt.is_approx(c->T_cam_cloud_gt, 1e-3));
}

TEST(Protocol, NuscenesWindowIsThePapersInput) {
  // 1600x900 -> scale 0.2 -> 320x180 -> centre crop 320x160.
  Rng rng(1);
  auto w = view_window(1600, 900, ProtocolSettings::nuscenes(), CropMode::kCentre, rng);
  ASSERT_TRUE(w.ok()) << w.error().message;
  EXPECT_EQ(w->resized_width, 320);
  EXPECT_EQ(w->resized_height, 180);
  EXPECT_EQ(w->x0, 0);
  EXPECT_EQ(w->y0, 10);
  EXPECT_EQ(ProtocolSettings::nuscenes().num_points, 40960);
}

TEST(Protocol, SettingsAreParameters) {
  auto s = ProtocolSettings::kitti();
  s.crop_width = 320;
  s.num_points = 1000;
  const ProtocolFrame f = test_frame(500, false);
  auto sample = make_sample(f, s, CropMode::kCentre, 1);
  ASSERT_TRUE(sample.ok()) << sample.error().message;
  EXPECT_EQ(sample->input.image.width, 320);
  EXPECT_EQ(sample->input.cloud.size(), 1000);  // 500 points, repeated up to 1000
  EXPECT_TRUE(sample->input.prior.empty());
  s.crop_width = 700;  // larger than 621
  auto too_big = make_sample(f, s, CropMode::kCentre, 1);
  ASSERT_FALSE(too_big.ok());
  EXPECT_NE(too_big.error().message.find("smaller than the 700x160 crop"), std::string::npos);
}
