#include "i2p/synth/nuscenes_writer.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <thread>
#include <vector>

#include "i2p/data/npy.hpp"
#include "i2p/data/nuscenes.hpp"
#include "i2p/data/random.hpp"

namespace i2p::synth {

namespace fs = std::filesystem;
using geometry::Pose;
using nlohmann::json;

namespace {

constexpr std::int64_t kFirstTimestampUs = 1533000000000000;  // mid-2018, like the devkit's logs
constexpr std::int64_t kSceneSpacingUs = 100000000;           // 100 s between scenes
constexpr double kLidarPeriodS = 0.05;                        // 20 Hz
constexpr float kCorridorHalfWidthM = 1.6f;  // the ego vehicle's path kept free (half width + drift)

Pose yaw_z(double yaw, const Eigen::Vector3d& t) {
  return Pose(Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ())), t);
}

json pose_json(const Pose& T) {
  Eigen::Quaterniond q = T.quaternion();
  if (q.w() < 0) q.coeffs() = -q.coeffs();  // the devkit's records have w >= 0
  const Eigen::Vector3d& t = T.translation_m();
  return {{"translation", {t.x(), t.y(), t.z()}}, {"rotation", {q.w(), q.x(), q.y(), q.z()}}};
}

// The ego's drive in the scene's world frame (x along the street): constant speed and yaw rate, centred so
// that the middle of the drive passes the world origin (where the street is built around) heading along +x.
struct Drive {
  double speed_mps = 0, heading0_rad = 0, yaw_rate_rps = 0, x0 = 0, y0 = 0;

  Eigen::Vector2d position(double t) const {
    if (std::abs(yaw_rate_rps) < 1e-9)
      return {x0 + speed_mps * t * std::cos(heading0_rad), y0 + speed_mps * t * std::sin(heading0_rad)};
    const double r = speed_mps / yaw_rate_rps, h = heading0_rad + yaw_rate_rps * t;
    return {x0 + r * (std::sin(h) - std::sin(heading0_rad)), y0 - r * (std::cos(h) - std::cos(heading0_rad))};
  }
  Pose T_world_ego(double t) const {
    const Eigen::Vector2d p = position(t);
    return yaw_z(heading0_rad + yaw_rate_rps * t, {p.x(), p.y(), 0.0});
  }
};

Drive make_drive(data::Rng& rng, double min_speed, double max_speed, double duration_s) {
  Drive d;
  d.speed_mps = rng.uniform(min_speed, max_speed);
  d.yaw_rate_rps = rng.uniform(-0.8, 0.8) * M_PI / 180;
  const double t_mid = duration_s / 2;
  d.heading0_rad =
      rng.uniform(-0.5, 0.5) * M_PI / 180 - d.yaw_rate_rps * t_mid;  // heading ~ +x at the middle
  const Eigen::Vector2d mid = d.position(t_mid);
  d.x0 = -mid.x();
  d.y0 = -mid.y();
  return d;
}

// nuScenes' mountings (a calibrated_sensor of scene-0061, jittered): LIDAR_TOP 0.99 m ahead of the rear axle
// and yawed -90 deg (x right, y forward); CAM_FRONT 1.70 m ahead, 1.51 m up, looking along the ego's x.
Pose lidar_mount(data::Rng& rng, double height_m) {
  const Eigen::Vector3d jitter(rng.normal(0, 0.003), rng.normal(0, 0.003), rng.normal(0, 0.003));
  return Pose::from_axis_angle(jitter, Eigen::Vector3d::Zero()) * yaw_z(-M_PI / 2, {0.986, 0.0, height_m});
}
Pose camera_mount(data::Rng& rng) {
  Eigen::Matrix3d R;  // columns: the camera's x (right), y (down), z (forward) in the ego frame
  R << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  const Eigen::Vector3d jitter(rng.normal(0, 0.004), rng.normal(0, 0.004), rng.normal(0, 0.004));
  const Pose T(R, Eigen::Vector3d(1.70 + rng.normal(0, 0.02), 0.016, 1.511 + rng.normal(0, 0.02)));
  return Pose::from_axis_angle(jitter, Eigen::Vector3d::Zero()) * T;
}

std::string hex_token(std::uint64_t a, std::uint64_t b) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%016llx%016llx", static_cast<unsigned long long>(a),
                static_cast<unsigned long long>(b));
  return buf;
}

struct SceneRecords {
  json log = json::array(), scene = json::array(), sample = json::array(), sample_data = json::array(),
       ego_pose = json::array(), calibrated_sensor = json::array();
};

Status write_sweep(const fs::path& path, const data::PointCloud& cloud) {
  std::vector<float> v;
  v.reserve(static_cast<size_t>(cloud.size()) * 5);
  for (Eigen::Index i = 0; i < cloud.size(); ++i)
    v.insert(v.end(),
             {cloud.xyz_m(0, i), cloud.xyz_m(1, i), cloud.xyz_m(2, i), 255.0f * cloud.intensity[i], 0.0f});
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(v.data()), static_cast<std::streamsize>(v.size() * sizeof(float)));
  if (!out) return io_error("cannot write " + path.string());
  return {};
}

class SceneWriter {
 public:
  SceneWriter(const fs::path& root, std::uint64_t seed, int index, int samples,
              const NuscenesSynthSettings& s, const std::string& lidar_sensor,
              const std::string& camera_sensor)
      : root_(root),
        seed_(data::derive_seed(seed, {static_cast<std::uint64_t>(index)})),
        index_(index),
        samples_(samples),
        s_(s),
        lidar_sensor_(lidar_sensor),
        camera_sensor_(camera_sensor) {}

  Result<SceneRecords> write(SceneInfo& info) {
    scene_ = generate_scene(seed_, &info, s_.scene_family);
    data::Rng rng(data::derive_seed(seed_, {0x5CE2E}));
    const int sweeps = s_.lead_in_sweeps + (samples_ - 1) * s_.sweeps_per_sample + 1;
    const double duration = (sweeps - 1) * kLidarPeriodS;
    drive_ = make_drive(rng, s_.min_speed_mps, s_.max_speed_mps, duration);
    const Eigen::Vector2d start = drive_.position(0), end = drive_.position(duration);
    clear_corridor(scene_, static_cast<float>(std::min(start.x(), end.x()) - 4),
                   static_cast<float>(std::max(start.x(), end.x()) + 6), 0.0f, kCorridorHalfWidthM);
    T_global_world_ = yaw_z(rng.uniform(-M_PI, M_PI), {rng.uniform(300, 1500), rng.uniform(600, 1800), 0.0});
    T_ego_lidar_ = lidar_mount(rng, s_.lidar.mount_height_m);
    T_ego_cam_ = camera_mount(rng);
    const double sun_el = rng.uniform(20, 65) * M_PI / 180, sun_az = rng.uniform(-M_PI, M_PI);
    sun_ = Eigen::Vector3f(static_cast<float>(std::cos(sun_el) * std::cos(sun_az)),
                           static_cast<float>(std::cos(sun_el) * std::sin(sun_az)),
                           static_cast<float>(std::sin(sun_el)));
    log_name_ = "n000-synthetic-" + std::to_string(index_);
    t0_us_ = kFirstTimestampUs + index_ * kSceneSpacingUs;

    SceneRecords R;
    const std::string log = token(1, 0), scene_token = token(2, 0), lidar_cal = token(3, 0),
                      cam_cal = token(3, 1);
    R.log.push_back({{"token", log},
                     {"logfile", log_name_},
                     {"vehicle", "synthetic"},
                     {"date_captured", "2018-08-01"},
                     {"location", "synthetic-" + info.style}});
    R.scene.push_back({{"token", scene_token},
                       {"log_token", log},
                       {"nbr_samples", samples_},
                       {"name", nuscenes_scene_name(index_)},
                       {"description", "synthetic " + info.style + " street"},
                       {"first_sample_token", token(4, 0)},
                       {"last_sample_token", token(4, samples_ - 1)}});
    json lc = pose_json(T_ego_lidar_), cc = pose_json(T_ego_cam_);
    lc.update({{"token", lidar_cal}, {"sensor_token", lidar_sensor_}, {"camera_intrinsic", json::array()}});
    const Eigen::Matrix3d K = s_.camera.K();
    cc.update({{"token", cam_cal},
               {"sensor_token", camera_sensor_},
               {"camera_intrinsic",
                {{K(0, 0), K(0, 1), K(0, 2)}, {K(1, 0), K(1, 1), K(1, 2)}, {K(2, 0), K(2, 1), K(2, 2)}}}});
    R.calibrated_sensor = {lc, cc};

    for (int k = 0; k < samples_; ++k)
      R.sample.push_back({{"token", token(4, k)},
                          {"timestamp", lidar_time_us(key_sweep(k))},
                          {"scene_token", scene_token},
                          {"prev", k > 0 ? token(4, k - 1) : ""},
                          {"next", k + 1 < samples_ ? token(4, k + 1) : ""}});
    for (int j = 0; j < sweeps; ++j)
      if (auto st = write_lidar(j, sweeps, lidar_cal, R); !st) return st.error();
    for (int k = 0; k < samples_; ++k)
      if (auto st = write_camera(k, cam_cal, rng, R); !st) return st.error();
    return R;
  }

 private:
  std::string token(std::uint64_t kind, int i) const {
    const auto k = static_cast<std::uint64_t>(i);
    return hex_token(data::derive_seed(seed_, {0x70C3, kind, k}),
                     data::derive_seed(seed_, {0x70C4, kind, k}));
  }
  int key_sweep(int k) const { return s_.lead_in_sweeps + k * s_.sweeps_per_sample; }
  std::int64_t lidar_time_us(int j) const {
    return t0_us_ + static_cast<std::int64_t>(std::llround(j * kLidarPeriodS * 1e6));
  }
  Pose T_global_ego(double t_s) const { return T_global_world_ * drive_.T_world_ego(t_s); }

  Status write_lidar(int j, int sweeps, const std::string& cal, SceneRecords& R) {
    const bool key = j >= s_.lead_in_sweeps && (j - s_.lead_in_sweeps) % s_.sweeps_per_sample == 0;
    const int sample = std::clamp((j - s_.lead_in_sweeps + s_.sweeps_per_sample - 1) / s_.sweeps_per_sample,
                                  0, samples_ - 1);
    const std::int64_t ts = lidar_time_us(j);
    const double t = j * kLidarPeriodS;
    const std::string dir = std::string(key ? "samples" : "sweeps") + "/" + data::kNuscenesLidarChannel;
    const std::string file = dir + "/" + log_name_ + "__LIDAR_TOP__" + std::to_string(ts) + ".pcd.bin";
    std::error_code ec;
    fs::create_directories(root_ / dir, ec);
    const auto cloud = simulate_scan(scene_ref(), s_.lidar, drive_.T_world_ego(t) * T_ego_lidar_,
                                     data::derive_seed(seed_, {0x11DA2, static_cast<std::uint64_t>(j)}));
    if (auto st = write_sweep(root_ / file, cloud); !st) return st;
    json ego = pose_json(T_global_ego(t));
    ego.update({{"token", token(5, j)}, {"timestamp", ts}});
    R.ego_pose.push_back(ego);
    R.sample_data.push_back({{"token", token(6, j)},
                             {"sample_token", token(4, sample)},
                             {"ego_pose_token", token(5, j)},
                             {"calibrated_sensor_token", cal},
                             {"timestamp", ts},
                             {"fileformat", "pcd"},
                             {"is_key_frame", key},
                             {"height", 0},
                             {"width", 0},
                             {"filename", file},
                             {"prev", j > 0 ? token(6, j - 1) : ""},
                             {"next", j + 1 < sweeps ? token(6, j + 1) : ""}});
    return {};
  }

  Status write_camera(int k, const std::string& cal, data::Rng& rng, SceneRecords& R) {
    const double t =
        key_sweep(k) * kLidarPeriodS + rng.uniform(-s_.max_camera_offset_s, s_.max_camera_offset_s);
    const std::int64_t ts = t0_us_ + static_cast<std::int64_t>(std::llround(t * 1e6));
    const std::string dir = "samples/CAM_FRONT",
                      file = dir + "/" + log_name_ + "__CAM_FRONT__" + std::to_string(ts) + ".jpg";
    const std::string tok = token(7, k);
    std::error_code ec;
    for (const char* d : {"samples/CAM_FRONT", "depth", "confidence", "depth_gt"})
      fs::create_directories(root_ / d, ec);
    data::ImageRgb8 image;
    data::GridF depth;
    render_camera(scene_ref(), s_.camera, drive_.T_world_ego(t) * T_ego_cam_, sun_, s_.pixel_noise,
                  data::derive_seed(seed_, {0x1A6E, static_cast<std::uint64_t>(k)}), image, depth);
    if (auto st = data::write_jpeg(root_ / file, image); !st) return st;
    const auto prior =
        data::simulate_prior_model(s_.prior_model, depth, s_.prior_level,
                                   data::derive_seed(seed_, {0xD397F, static_cast<std::uint64_t>(k)}));
    const std::vector<long> shape = {depth.height, depth.width};
    if (auto st = data::write_npy(root_ / "depth" / (tok + ".npy"), shape, prior.prior.depth_m.values); !st)
      return st;
    if (auto st = data::write_npy(root_ / "confidence" / (tok + ".npy"), shape, prior.uncertainty.values);
        !st)
      return st;
    if (auto st = data::write_npy(root_ / "depth_gt" / (tok + ".npy"), shape, depth.values); !st) return st;
    json ego = pose_json(T_global_ego(t));
    ego.update({{"token", token(8, k)}, {"timestamp", ts}});
    R.ego_pose.push_back(ego);
    R.sample_data.push_back({{"token", tok},
                             {"sample_token", token(4, k)},
                             {"ego_pose_token", token(8, k)},
                             {"calibrated_sensor_token", cal},
                             {"timestamp", ts},
                             {"fileformat", "jpg"},
                             {"is_key_frame", true},
                             {"height", s_.camera.height},
                             {"width", s_.camera.width},
                             {"filename", file},
                             {"prev", k > 0 ? token(7, k - 1) : ""},
                             {"next", k + 1 < samples_ ? token(7, k + 1) : ""}});
    return {};
  }

  const Scene& scene_ref() const { return scene_; }

  fs::path root_;
  std::uint64_t seed_;
  int index_, samples_;
  NuscenesSynthSettings s_;
  std::string lidar_sensor_, camera_sensor_, log_name_;
  Scene scene_;
  Drive drive_;
  Pose T_global_world_, T_ego_lidar_, T_ego_cam_;
  Eigen::Vector3f sun_;
  std::int64_t t0_us_ = 0;
};

Status write_table(const fs::path& dir, const std::string& name, const json& rows) {
  std::ofstream out(dir / (name + ".json"));
  out << rows.dump(1);
  if (!out) return io_error("cannot write " + (dir / (name + ".json")).string());
  return {};
}

}  // namespace

std::string nuscenes_scene_name(int k) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "scene-%04d", k);
  return buf;
}

Status write_nuscenes_dataset(const fs::path& root, int count, std::uint64_t seed,
                              const NuscenesSynthSettings& s, int threads,
                              const std::function<void(int, const SceneInfo&)>& on_scene) {
  if (count < 1) return invalid_argument("--count must be at least 1");
  if (s.samples_per_scene < 1 || s.sweeps_per_sample < 1 || s.lead_in_sweeps < 0)
    return invalid_argument("samples per scene and sweeps per sample must be >= 1, lead-in sweeps >= 0");
  const fs::path dir = root / s.version;
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return io_error("cannot create " + dir.string() + ": " + ec.message());
  const std::string lidar_sensor =
      hex_token(data::derive_seed(seed, {0x5E750, 0}), data::derive_seed(seed, {0x5E751, 0}));
  const std::string camera_sensor =
      hex_token(data::derive_seed(seed, {0x5E750, 1}), data::derive_seed(seed, {0x5E751, 1}));
  const int scenes = (count + s.samples_per_scene - 1) / s.samples_per_scene;
  std::vector<std::optional<Result<SceneRecords>>> results(static_cast<size_t>(scenes));
  std::atomic<int> next{0};
  std::mutex report;
  auto worker = [&] {
    for (int k = next++; k < scenes; k = next++) {
      const int samples = std::min(s.samples_per_scene, count - k * s.samples_per_scene);
      SceneWriter w(root, seed, k, samples, s, lidar_sensor, camera_sensor);
      SceneInfo info;
      results[static_cast<size_t>(k)] = w.write(info);
      if (on_scene) {
        std::lock_guard<std::mutex> lock(report);
        on_scene(k, info);
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < std::max(1, threads); ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();

  SceneRecords all;
  for (auto& r : results) {
    if (!*r) return r->error();
    for (auto [into, from] : {std::pair{&all.log, &(*r)->log},
                              {&all.scene, &(*r)->scene},
                              {&all.sample, &(*r)->sample},
                              {&all.sample_data, &(*r)->sample_data},
                              {&all.ego_pose, &(*r)->ego_pose},
                              {&all.calibrated_sensor, &(*r)->calibrated_sensor}})
      for (auto& row : *from) into->push_back(std::move(row));
  }
  const json sensor = {
      {{"token", lidar_sensor}, {"channel", data::kNuscenesLidarChannel}, {"modality", "lidar"}},
      {{"token", camera_sensor}, {"channel", "CAM_FRONT"}, {"modality", "camera"}}};
  for (const auto& [name, rows] : {std::pair<std::string, const json*>{"sensor", &sensor},
                                   {"log", &all.log},
                                   {"scene", &all.scene},
                                   {"sample", &all.sample},
                                   {"sample_data", &all.sample_data},
                                   {"ego_pose", &all.ego_pose},
                                   {"calibrated_sensor", &all.calibrated_sensor}})
    if (auto st = write_table(dir, name, *rows); !st) return st;
  return {};
}

}  // namespace i2p::synth
