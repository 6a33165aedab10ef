// Synthetic datasets in the nuScenes devkit's layout (data/nuscenes.hpp), so every nuScenes path runs without
// real data: each synthetic scene is a procedural street (scene.hpp) driven along by an ego vehicle at a
// constant speed and yaw rate, with a 20 Hz HDL-32E on its roof (one instantaneous sweep per 50 ms, so a
// static scene's sweeps merge exactly through the ego poses) and a 1600x900 front camera whose key frame is
// taken a few milliseconds off the LiDAR's. The tables carry consistent tokens; the prior simulated from the
// rendered depth is written as ROOT/depth/<camera token>.npy and ROOT/confidence/<token>.npy
// (UniDepthV2-style uncertainty), the exact depth as ROOT/depth_gt/<token>.npy.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>

#include "i2p/common/result.hpp"
#include "i2p/synth/generator.hpp"

namespace i2p::synth {

struct NuscenesSynthSettings {
  std::string version = "v1.0-mini";  // the tables' folder
  int samples_per_scene = 10;         // key frames per scene (2 Hz)
  int sweeps_per_sample = 10;         // LiDAR sweeps between key frames (20 Hz)
  int lead_in_sweeps = 0;  // sweeps before a scene's first key frame (0: it has none, as the devkit's)
  LidarSettings lidar = LidarSettings::hdl32e();
  // CAM_FRONT of nuScenes' calibration (fx = fy = 1266.4 px, 1600x900).
  geometry::PinholeCamera camera{1266.417, 1266.417, 816.267, 491.507, 1600, 900};
  SceneFamily scene_family = kDefaultSceneFamily;  // of every scene (kMixed: drawn per scene)
  data::PriorLevel prior_level = data::PriorLevel::kDefault;
  data::PriorModel prior_model = data::PriorModel::kLayered;
  double pixel_noise = 2.0;                          // image noise std, 8-bit levels
  double min_speed_mps = 0.0, max_speed_mps = 12.0;  // ego speed ~ U(min, max)
  double max_camera_offset_s = 0.02;                 // |t_camera - t_lidar| of a key frame <= this
};

// "scene-0007": the name of synthetic scene k.
std::string nuscenes_scene_name(int k);

// Writes `count` key-frame samples (ceil(count / samples_per_scene) scenes) under root; scene k uses
// derive_seed(seed, {k}). on_scene (optional, called from worker threads one at a time) reports each scene.
Status write_nuscenes_dataset(const std::filesystem::path& root, int count, std::uint64_t seed,
                              const NuscenesSynthSettings& settings, int threads,
                              const std::function<void(int scene, const SceneInfo& info)>& on_scene = {});

}  // namespace i2p::synth
