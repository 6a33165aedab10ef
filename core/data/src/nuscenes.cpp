#include "i2p/data/nuscenes.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <unordered_map>
#include <unordered_set>

#include "json_table.hpp"

namespace i2p::data {

namespace fs = std::filesystem;
using geometry::Pose;
using json_table::Record;

struct NuscenesDataset::Tables {
  struct Calibration {
    bool is_camera = false;
    Pose T_ego_sensor;
    Eigen::Matrix3d K = Eigen::Matrix3d::Identity();  // cameras only
  };
  struct SampleData {
    std::string sample_token, ego_pose_token, calibration_token, prev, filename;
    std::int64_t timestamp_us = 0;
    int width = 0, height = 0;
  };
  std::unordered_map<std::string, Calibration> calibrations;  // of LIDAR_TOP and the chosen camera
  std::unordered_map<std::string, SampleData> sample_data;    // LIDAR_TOP (all) and the camera's key frames
  std::unordered_map<std::string, Pose> ego_poses;            // those the kept sample_data name

  Result<const SampleData*> record(const std::string& token, const std::string& what) const {
    auto it = sample_data.find(token);
    if (it == sample_data.end())
      return invalid_argument(what + ": sample_data token " + token + " points nowhere");
    return &it->second;
  }
  // (T_global_ego, T_ego_sensor) of one sample_data record.
  Result<std::pair<Pose, Pose>> ego_and_sensor(const SampleData& sd, const std::string& token) const {
    auto cal = calibrations.find(sd.calibration_token);
    if (cal == calibrations.end())
      return invalid_argument("sample_data " + token + ": calibrated_sensor token " + sd.calibration_token +
                              " points nowhere");
    auto ego = ego_poses.find(sd.ego_pose_token);
    if (ego == ego_poses.end())
      return invalid_argument("sample_data " + token + ": ego_pose token " + sd.ego_pose_token +
                              " points nowhere");
    return std::make_pair(ego->second, cal->second.T_ego_sensor);
  }
};

namespace {

using Tables = NuscenesDataset::Tables;

#define I2P_TRY_ASSIGN(var, expr)       \
  auto var##_r = (expr);                \
  if (!var##_r) return var##_r.error(); \
  auto var = std::move(*var##_r)

Result<Pose> pose_of(const Record& r) {
  I2P_TRY_ASSIGN(t, r.numbers("translation", 3));
  I2P_TRY_ASSIGN(q, r.numbers("rotation", 4));
  return nuscenes_pose(t, q, r.where);
}

struct Loaded {
  std::unordered_map<std::string, std::string> sensor_channel;         // sensor token -> channel
  std::unordered_map<std::string, bool> calibration_is_camera;         // for the kept calibrated sensors
  std::unordered_map<std::string, std::string> lidar_key, camera_key;  // sample token -> sample_data token
  struct Sample {
    std::string scene_token;
    std::int64_t timestamp_us = 0;
  };
  std::unordered_map<std::string, Sample> samples;
  struct Scene {
    std::string name, log_token;
  };
  std::unordered_map<std::string, Scene> scenes;
  std::unordered_map<std::string, std::string> log_location;
};

Status read_sensors(const fs::path& dir, const NuscenesOptions& o, Loaded& L) {
  auto st = json_table::read(dir / "sensor.json", "sensor", [&](const Record& r) -> Status {
    I2P_TRY_ASSIGN(token, r.string("token"));
    I2P_TRY_ASSIGN(channel, r.string("channel"));
    if (channel == kNuscenesLidarChannel || channel == o.camera) L.sensor_channel[token] = channel;
    return {};
  });
  if (!st) return st;
  for (const std::string& want : {std::string(kNuscenesLidarChannel), o.camera}) {
    const bool found = std::any_of(L.sensor_channel.begin(), L.sensor_channel.end(),
                                   [&](const auto& kv) { return kv.second == want; });
    if (!found)
      return not_found((dir / "sensor.json").string() + " has no channel '" + want.substr(0, 64) + "'");
  }
  return {};
}

Status read_calibrations(const fs::path& dir, Loaded& L, Tables& T) {
  return json_table::read(
      dir / "calibrated_sensor.json", "calibrated_sensor", [&](const Record& r) -> Status {
        I2P_TRY_ASSIGN(sensor, r.string("sensor_token"));
        auto ch = L.sensor_channel.find(sensor);
        if (ch == L.sensor_channel.end()) return {};
        I2P_TRY_ASSIGN(token, r.string("token"));
        I2P_TRY_ASSIGN(pose, pose_of(r));
        Tables::Calibration c;
        c.T_ego_sensor = pose;
        c.is_camera = ch->second != kNuscenesLidarChannel;
        if (c.is_camera) {
          I2P_TRY_ASSIGN(k, r.numbers("camera_intrinsic", 9));
          for (int i = 0; i < 9; ++i) c.K(i / 3, i % 3) = k[static_cast<size_t>(i)];
          if (!(c.K(0, 0) > 0 && c.K(1, 1) > 0))
            return invalid_argument(r.where + ": camera_intrinsic has non-positive focal lengths");
        }
        L.calibration_is_camera[token] = c.is_camera;
        T.calibrations.emplace(token, c);
        return {};
      });
}

Status read_sample_data(const fs::path& dir, Loaded& L, Tables& T) {
  return json_table::read(dir / "sample_data.json", "sample_data", [&](const Record& r) -> Status {
    I2P_TRY_ASSIGN(calibration, r.string("calibrated_sensor_token"));
    auto cal = L.calibration_is_camera.find(calibration);
    if (cal == L.calibration_is_camera.end()) return {};
    I2P_TRY_ASSIGN(key, r.boolean("is_key_frame"));
    if (cal->second && !key) return {};  // only the camera's key frames are paired
    Tables::SampleData sd;
    sd.calibration_token = calibration;
    I2P_TRY_ASSIGN(token, r.string("token"));
    I2P_TRY_ASSIGN(sample, r.string("sample_token"));
    I2P_TRY_ASSIGN(ego, r.string("ego_pose_token"));
    I2P_TRY_ASSIGN(prev, r.string("prev"));
    I2P_TRY_ASSIGN(filename, r.string("filename"));
    I2P_TRY_ASSIGN(timestamp, r.integer("timestamp"));
    sd.sample_token = sample;
    sd.ego_pose_token = ego;
    sd.prev = prev;
    sd.filename = filename;
    sd.timestamp_us = timestamp;
    if (cal->second) {
      I2P_TRY_ASSIGN(w, r.integer("width"));
      I2P_TRY_ASSIGN(h, r.integer("height"));
      if (w <= 0 || h <= 0 || w > 20000 || h > 20000)
        return invalid_argument(r.where + ": image size out of range");
      sd.width = static_cast<int>(w);
      sd.height = static_cast<int>(h);
    }
    if (key) (cal->second ? L.camera_key : L.lidar_key)[sample] = token;
    T.sample_data.emplace(token, std::move(sd));
    return {};
  });
}

Status read_ego_poses(const fs::path& dir, Tables& T) {
  std::unordered_set<std::string> wanted;
  for (const auto& [token, sd] : T.sample_data) wanted.insert(sd.ego_pose_token);
  return json_table::read(dir / "ego_pose.json", "ego_pose", [&](const Record& r) -> Status {
    I2P_TRY_ASSIGN(token, r.string("token"));
    if (!wanted.count(token)) return {};
    I2P_TRY_ASSIGN(pose, pose_of(r));
    T.ego_poses.emplace(token, pose);
    return {};
  });
}

Status read_samples_scenes_logs(const fs::path& dir, Loaded& L) {
  auto st = json_table::read(dir / "sample.json", "sample", [&](const Record& r) -> Status {
    I2P_TRY_ASSIGN(token, r.string("token"));
    I2P_TRY_ASSIGN(scene, r.string("scene_token"));
    I2P_TRY_ASSIGN(timestamp, r.integer("timestamp"));
    L.samples[token] = {scene, timestamp};
    return {};
  });
  if (!st) return st;
  st = json_table::read(dir / "scene.json", "scene", [&](const Record& r) -> Status {
    I2P_TRY_ASSIGN(token, r.string("token"));
    I2P_TRY_ASSIGN(name, r.string("name"));
    I2P_TRY_ASSIGN(log, r.string("log_token"));
    L.scenes[token] = {name, log};
    return {};
  });
  if (!st) return st;
  return json_table::read(dir / "log.json", "log", [&](const Record& r) -> Status {
    I2P_TRY_ASSIGN(token, r.string("token"));
    I2P_TRY_ASSIGN(location, r.string("location"));
    L.log_location[token] = location;
    return {};
  });
}

// Drops the vehicle's own returns (|x| and |y| within kNuscenesEgoRadiusM of the sensor).
PointCloud without_ego_returns(const PointCloud& c) {
  PointCloud out;
  std::vector<Eigen::Index> keep;
  keep.reserve(static_cast<size_t>(c.size()));
  for (Eigen::Index i = 0; i < c.size(); ++i)
    if (std::abs(c.xyz_m(0, i)) >= kNuscenesEgoRadiusM || std::abs(c.xyz_m(1, i)) >= kNuscenesEgoRadiusM)
      keep.push_back(i);
  out.xyz_m.resize(3, static_cast<Eigen::Index>(keep.size()));
  out.intensity.resize(static_cast<Eigen::Index>(keep.size()));
  for (size_t k = 0; k < keep.size(); ++k) {
    out.xyz_m.col(static_cast<Eigen::Index>(k)) = c.xyz_m.col(keep[k]);
    out.intensity[static_cast<Eigen::Index>(k)] = c.has_intensity() ? c.intensity[keep[k]] : 0.0f;
  }
  return out;
}

void append(PointCloud& into, const Eigen::Matrix3Xf& xyz, const Eigen::VectorXf& intensity) {
  const Eigen::Index n0 = into.size(), n = xyz.cols();
  into.xyz_m.conservativeResize(3, n0 + n);
  into.intensity.conservativeResize(n0 + n);
  into.xyz_m.rightCols(n) = xyz;
  into.intensity.tail(n) = intensity;
}

}  // namespace

Pose nuscenes_T_cam_lidar(const Pose& T_ego_lidar, const Pose& T_global_ego_at_lidar,
                          const Pose& T_global_ego_at_cam, const Pose& T_ego_cam) {
  return T_ego_cam.inverse() * T_global_ego_at_cam.inverse() * T_global_ego_at_lidar * T_ego_lidar;
}

Result<Pose> nuscenes_pose(const std::vector<double>& t, const std::vector<double>& q,
                           const std::string& what) {
  if (t.size() != 3 || q.size() != 4)
    return invalid_argument(what + ": a pose needs 3 translation and 4 rotation values");
  const Eigen::Quaterniond quat(q[0], q[1], q[2], q[3]);
  if (!(std::abs(quat.norm() - 1.0) <= 1e-3))
    return invalid_argument(what + ": rotation is not a unit quaternion [w, x, y, z] (norm " +
                            std::to_string(quat.norm()) + ")");
  return Pose(quat.normalized(), Eigen::Vector3d(t[0], t[1], t[2]));
}

Result<PointCloud> parse_nuscenes_pcd_bin(const void* data, size_t bytes, const std::string& what) {
  constexpr size_t kStride = 5 * sizeof(float);
  if (bytes == 0) return invalid_argument(what + ": the point cloud is empty");
  if (bytes % kStride != 0)
    return invalid_argument(what + ": " + std::to_string(bytes) +
                            " bytes is not a multiple of 20 (5 float32 per point)");
  const auto n = static_cast<Eigen::Index>(bytes / kStride);
  PointCloud cloud;
  cloud.xyz_m.resize(3, n);
  cloud.intensity.resize(n);
  const auto* p = static_cast<const unsigned char*>(data);
  for (Eigen::Index i = 0; i < n; ++i) {
    float v[5];
    std::memcpy(v, p + static_cast<size_t>(i) * kStride, sizeof v);
    if (!std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2]) || !std::isfinite(v[3]))
      return invalid_argument(what + ": point " + std::to_string(i) + " has a non-finite value");
    cloud.xyz_m.col(i) << v[0], v[1], v[2];
    cloud.intensity[i] = std::clamp(v[3] / 255.0f, 0.0f, 1.0f);
  }
  return cloud;
}

Result<PointCloud> read_nuscenes_pcd_bin(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return not_found("LiDAR file " + path.string() + " cannot be opened");
  std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return parse_nuscenes_pcd_bin(bytes.data(), bytes.size(), path.string());
}

Result<NuscenesDataset> NuscenesDataset::open(const fs::path& root, const NuscenesOptions& o) {
  if (o.sweeps < 1) return invalid_argument("--sweeps must be at least 1 (1 = the key frame only)");
  const fs::path dir = root / o.version;
  std::error_code ec;
  if (!fs::is_directory(dir, ec))
    return not_found("--root " + root.string() + ": no folder '" + o.version.substr(0, 64) +
                     "' (the devkit layout is ROOT/<version>/*.json; --version names it)");
  Loaded L;
  auto tables = std::make_shared<Tables>();
  if (auto st = read_sensors(dir, o, L); !st) return st.error();
  if (auto st = read_calibrations(dir, L, *tables); !st) return st.error();
  if (auto st = read_sample_data(dir, L, *tables); !st) return st.error();
  if (auto st = read_ego_poses(dir, *tables); !st) return st.error();
  if (auto st = read_samples_scenes_logs(dir, L); !st) return st.error();

  std::unordered_set<std::string> wanted(o.scenes.begin(), o.scenes.end());
  for (const auto& name : o.scenes) {
    const bool known =
        std::any_of(L.scenes.begin(), L.scenes.end(), [&](const auto& kv) { return kv.second.name == name; });
    if (!known)
      return not_found("--scenes: scene '" + name.substr(0, 64) + "' is not in " +
                       (dir / "scene.json").string());
  }
  NuscenesDataset ds;
  ds.root_ = root;
  ds.options_ = o;
  for (const auto& [sample_token, lidar_token] : L.lidar_key) {
    auto cam = L.camera_key.find(sample_token);
    if (cam == L.camera_key.end()) continue;
    auto sample = L.samples.find(sample_token);
    if (sample == L.samples.end())
      return invalid_argument("sample_data " + lidar_token + ": sample token " + sample_token +
                              " points nowhere");
    auto scene = L.scenes.find(sample->second.scene_token);
    if (scene == L.scenes.end())
      return invalid_argument("sample " + sample_token + ": scene token " + sample->second.scene_token +
                              " points nowhere");
    if (!wanted.empty() && !wanted.count(scene->second.name)) continue;
    NuscenesSampleRef ref;
    ref.sample_token = sample_token;
    ref.scene_name = scene->second.name;
    auto log = L.log_location.find(scene->second.log_token);
    ref.location = log == L.log_location.end() ? "" : log->second;
    ref.timestamp_us = sample->second.timestamp_us;
    ref.camera_token = cam->second;
    ref.lidar_token = lidar_token;
    ref.image = root / tables->sample_data.at(cam->second).filename;
    ref.lidar = root / tables->sample_data.at(lidar_token).filename;
    ref.depth_npy = root / "depth" / (cam->second + ".npy");
    ref.confidence_npy = root / "confidence" / (cam->second + ".npy");
    // Dangling tokens of the pair are reported now, not when the sample is loaded.
    for (const auto& token : {ref.camera_token, ref.lidar_token})
      if (auto r = tables->ego_and_sensor(tables->sample_data.at(token), token); !r) return r.error();
    ds.samples_.push_back(std::move(ref));
  }
  std::sort(ds.samples_.begin(), ds.samples_.end(), [](const auto& a, const auto& b) {
    return a.scene_name != b.scene_name ? a.scene_name < b.scene_name : a.timestamp_us < b.timestamp_us;
  });
  if (ds.samples_.empty())
    return not_found("--root " + root.string() + ": no sample with both a " + o.camera.substr(0, 64) +
                     " and a LIDAR_TOP key frame" + (o.scenes.empty() ? "" : " in the chosen scenes"));
  ds.tables_ = std::move(tables);
  return ds;
}

Status NuscenesDataset::select(const std::vector<std::string>& tokens) {
  std::vector<NuscenesSampleRef> kept;
  for (const auto& token : tokens) {
    auto it = std::find_if(samples_.begin(), samples_.end(),
                           [&](const auto& s) { return s.sample_token == token; });
    if (it == samples_.end())
      return not_found("--frames: sample '" + token.substr(0, 64) + "' is not in " + root_.string());
    kept.push_back(*it);
  }
  samples_ = std::move(kept);
  return {};
}

Result<Pose> NuscenesDataset::T_cam_lidar(const std::string& camera_token,
                                          const std::string& lidar_token) const {
  I2P_TRY_ASSIGN(cam, tables_->record(camera_token, "camera"));
  I2P_TRY_ASSIGN(lidar, tables_->record(lidar_token, "LiDAR"));
  I2P_TRY_ASSIGN(cam_poses, tables_->ego_and_sensor(*cam, camera_token));
  I2P_TRY_ASSIGN(lidar_poses, tables_->ego_and_sensor(*lidar, lidar_token));
  return nuscenes_T_cam_lidar(lidar_poses.second, lidar_poses.first, cam_poses.first, cam_poses.second);
}

Result<NuscenesFrame> NuscenesDataset::load(const NuscenesSampleRef& ref) const {
  const Tables& T = *tables_;
  const auto& cam = T.sample_data.at(ref.camera_token);
  NuscenesFrame f;
  f.id = ref.sample_token;
  I2P_TRY_ASSIGN(gt, T_cam_lidar(ref.camera_token, ref.lidar_token));
  f.T_cam_lidar = gt;
  I2P_TRY_ASSIGN(image, read_image(ref.image));
  if (image.width != cam.width || image.height != cam.height)
    return invalid_argument(ref.image.string() + ": the image is " + std::to_string(image.width) + "x" +
                            std::to_string(image.height) + " but sample_data says " +
                            std::to_string(cam.width) + "x" + std::to_string(cam.height));
  f.image = std::move(image);
  f.camera = geometry::PinholeCamera::from_K(T.calibrations.at(cam.calibration_token).K, f.image.width,
                                             f.image.height);

  I2P_TRY_ASSIGN(key_cloud, read_nuscenes_pcd_bin(ref.lidar));
  f.cloud_lidar = without_ego_returns(key_cloud);
  f.sweeps_requested = options_.sweeps;
  f.sweeps_used = 1;
  I2P_TRY_ASSIGN(key_poses, T.ego_and_sensor(T.sample_data.at(ref.lidar_token), ref.lidar_token));
  // T_keylidar_global, then each earlier sweep through its own ego pose and calibration.
  const Pose T_keylidar_global = key_poses.second.inverse() * key_poses.first.inverse();
  std::string token = T.sample_data.at(ref.lidar_token).prev;
  int missing = 0;
  for (int k = 1; k < options_.sweeps && !token.empty(); ++k) {
    I2P_TRY_ASSIGN(sd, T.record(token, "sample_data " + ref.lidar_token + " (prev chain)"));
    const fs::path path = root_ / sd->filename;
    std::error_code ec;
    if (!fs::exists(path, ec)) {
      ++missing;
    } else {
      I2P_TRY_ASSIGN(sweep, read_nuscenes_pcd_bin(path));
      I2P_TRY_ASSIGN(poses, T.ego_and_sensor(*sd, token));
      const PointCloud kept = without_ego_returns(sweep);
      append(f.cloud_lidar, (T_keylidar_global * poses.first * poses.second).apply(kept.xyz_m),
             kept.intensity);
      ++f.sweeps_used;
    }
    token = sd->prev;
  }
  if (f.sweeps_used < f.sweeps_requested) {
    f.sweeps_note =
        std::to_string(f.sweeps_used) + " of " + std::to_string(f.sweeps_requested) + " sweeps merged";
    if (missing > 0)
      f.sweeps_note += "; " + std::to_string(missing) + " sweep file(s) missing (no sweeps/ folder?)";
    if (f.sweeps_used + missing < f.sweeps_requested)
      f.sweeps_note += "; the scene's LiDAR stream holds only " +
                       std::to_string(f.sweeps_used + missing - 1) + " sweep(s) before this key frame";
  }
  return f;
}

}  // namespace i2p::data
