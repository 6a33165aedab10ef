#include <cstdio>

#include "i2p/data/random.hpp"
#include "i2p/geometry/axes.hpp"
#include "i2p/synth/generator.hpp"

namespace i2p::synth {

namespace {

// KITTI's Velodyne-to-cam-0 mounting: x_cam = -y_velo, y_cam = -z_velo, z_cam = x_velo, camera 27 cm ahead
// of and 8 cm below the LiDAR (object-split calibration files, e.g. 000001), jittered per seed.
geometry::Pose kitti_like_T_cam0_velo(data::Rng& rng) {
  const Eigen::Matrix3d R = geometry::R_camaxes_lidar();
  const Eigen::Vector3d jitter(rng.normal(0, 0.003), rng.normal(0, 0.003), rng.normal(0, 0.003));  // ~0.2 deg
  const Eigen::Vector3d t(-0.004 + rng.normal(0, 0.01), -0.076 + rng.normal(0, 0.01),
                          -0.272 + rng.normal(0, 0.01));
  return geometry::Pose::from_axis_angle(jitter, Eigen::Vector3d::Zero()) * geometry::Pose(R, t);
}

}  // namespace

SyntheticFrame make_synthetic_frame(std::uint64_t seed, const SynthSettings& settings) {
  SceneInfo info;
  const Scene scene = generate_scene(seed, &info, settings.scene_family);
  return render_synthetic_frame(scene, info, seed, settings);
}

SyntheticFrame render_synthetic_frame(const Scene& scene, const SceneInfo& info, std::uint64_t seed,
                                      const SynthSettings& settings) {
  SyntheticFrame f;
  f.info = info;
  data::Rng rng(data::derive_seed(seed, {0xCA11B}));
  const geometry::Pose T_cam0_velo = kitti_like_T_cam0_velo(rng);
  f.t_cam2_cam0_m = Eigen::Vector3d(0.0599, 0.0003, 0.0027);  // K^-1 P2[:, 3] of KITTI's object calibration
  f.T_cam_velo = geometry::Pose::from_translation(f.t_cam2_cam0_m) * T_cam0_velo;
  f.camera = settings.camera;
  const geometry::Pose T_world_velo = geometry::Pose::from_translation({0, 0, settings.lidar.mount_height_m});
  const geometry::Pose T_world_cam = T_world_velo * f.T_cam_velo.inverse();
  // Sun: 20..65 deg above the horizon, any azimuth.
  const double sun_el = rng.uniform(20, 65) * M_PI / 180, sun_az = rng.uniform(-M_PI, M_PI);
  const Eigen::Vector3f sun(static_cast<float>(std::cos(sun_el) * std::cos(sun_az)),
                            static_cast<float>(std::cos(sun_el) * std::sin(sun_az)),
                            static_cast<float>(std::sin(sun_el)));
  render_camera(scene, f.camera, T_world_cam, sun, settings.pixel_noise, data::derive_seed(seed, {0x1A6E}),
                f.image, f.depth_gt_m);
  f.cloud_velo = simulate_scan(scene, settings.lidar, data::derive_seed(seed, {0x11DA2}));
  f.prior = data::simulate_prior_model(settings.prior_model, f.depth_gt_m, settings.prior_level,
                                       data::derive_seed(seed, {0xD397F}));
  return f;
}

std::string kitti_calibration_text(const SyntheticFrame& f) {
  const Eigen::Matrix3d K = f.camera.K();
  auto line = [](const char* key, const Eigen::MatrixXd& M) {
    std::string s = key;
    s += ":";
    char buf[32];
    for (int r = 0; r < M.rows(); ++r)
      for (int c = 0; c < M.cols(); ++c) {
        std::snprintf(buf, sizeof buf, " %.12e", M(r, c));
        s += buf;
      }
    return s + "\n";
  };
  auto P = [&](const Eigen::Vector3d& t_cam_cam0) {
    Eigen::Matrix<double, 3, 4> M;
    M << K, K * t_cam_cam0;
    return Eigen::MatrixXd(M);
  };
  const geometry::Pose T_cam0_velo = geometry::Pose::from_translation(-f.t_cam2_cam0_m) * f.T_cam_velo;
  const Eigen::MatrixXd Tr = T_cam0_velo.matrix().topRows<3>();
  Eigen::Matrix<double, 3, 4> imu;
  imu << 1, 0, 0, -0.81, 0, 1, 0, 0.32, 0, 0, 1, -0.8;
  return line("P0", P({0, 0, 0})) + line("P1", P({-0.537, 0, 0})) + line("P2", P(f.t_cam2_cam0_m)) +
         line("P3", P({-0.4727, 0.0033, 0.0027})) + line("R0_rect", Eigen::Matrix3d::Identity()) +
         line("Tr_velo_to_cam", Tr) + line("Tr_imu_to_velo", imu);
}

}  // namespace i2p::synth
