// The evaluation harness: runs one engine over a source of protocol samples and summarises the paper's
// table row (RTE, RRE mean +- std, Acc) with the engine's latency.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "i2p/common/result.hpp"
#include "i2p/data/nuscenes.hpp"
#include "i2p/data/prior_models.hpp"
#include "i2p/data/protocol.hpp"
#include "i2p/data/simulated_prior.hpp"
#include "i2p/engines/engine.hpp"
#include "i2p/geometry/metrics.hpp"
#include "i2p/synth/generator.hpp"

namespace i2p::eval {

// A finite, indexable set of samples; sample(i) is deterministic and safe to call from several threads.
class SampleSource {
 public:
  virtual ~SampleSource() = default;
  virtual size_t size() const = 0;
  virtual Result<data::Sample> sample(size_t index) const = 0;
  virtual std::string data_name() const = 0;    // "kitti", "kitti-odometry", "nuscenes", "synthetic"
  virtual std::string prior_label() const = 0;  // e.g. "simulated (default) from LiDAR", "npy (uncertainty)"
  virtual std::string scene_label() const { return {}; }  // synthetic: the scene family, e.g. "highway"
};

enum class PriorSource { kSimulated, kNpy, kNone };
Result<PriorSource> parse_prior_source(const std::string& name);  // "simulated" | "npy" | "none"

struct KittiSourceOptions {
  std::filesystem::path root;          // holds training/ (object) or sequences/ (odometry)
  std::vector<std::string> frames;     // empty = every frame found
  std::vector<std::string> sequences;  // odometry only; empty = all
  int perturbations = 1;               // samples per frame
  std::uint64_t seed = 0;
  PriorSource prior = PriorSource::kSimulated;
  data::PriorLevel prior_level = data::PriorLevel::kDefault;
  data::PriorModel prior_model = data::PriorModel::kLayered;  // of the simulated prior (prior_models.hpp)
  data::ConfidenceKind npy_confidence_kind = data::ConfidenceKind::kUniDepthUncertainty;
  data::ProtocolSettings protocol;
  data::CropMode crop = data::CropMode::kCentre;
};
Result<std::unique_ptr<SampleSource>> make_kitti_source(const KittiSourceOptions& options);

// nuScenes samples (data/nuscenes.hpp), one per key frame; the frame id is the sample token. Each sample's
// diagnostics carry {"sweeps", merged} and {"sweeps_requested", asked}.
struct NuscenesSourceOptions {
  std::filesystem::path root;       // holds <version>/, samples/, sweeps/
  data::NuscenesOptions dataset;    // version, camera, scenes, sweeps
  std::vector<std::string> frames;  // sample tokens; empty = every sample
  int perturbations = 1;
  std::uint64_t seed = 0;
  PriorSource prior =
      PriorSource::kSimulated;  // simulated: from the merged LiDAR; npy: ROOT/depth/<camera token>.npy
  data::PriorLevel prior_level = data::PriorLevel::kDefault;
  data::PriorModel prior_model = data::PriorModel::kLayered;  // of the simulated prior (prior_models.hpp)
  data::ConfidenceKind npy_confidence_kind = data::ConfidenceKind::kUniDepthUncertainty;
  data::ProtocolSettings protocol = data::ProtocolSettings::nuscenes();
  data::CropMode crop = data::CropMode::kCentre;
};
Result<std::unique_ptr<SampleSource>> make_nuscenes_source(const NuscenesSourceOptions& options);

// Synthetic scenes generated on the fly: scene f is scene f of `i2p-synth --seed S` (id "%06d"), perturbed
// like a KITTI frame with the same id, so `--data synthetic --seed S` and `--data kitti --root DIR --prior
// npy` on `i2p-synth --out DIR --seed S` give the same samples.
struct SyntheticSourceOptions {
  int count = 1;
  std::vector<std::string> frames;  // scene ids ("000098") among the count; empty = all of them, in order
  int perturbations = 1;
  std::uint64_t seed = 0;
  PriorSource prior = PriorSource::kSimulated;  // kSimulated or kNone
  data::PriorLevel prior_level = data::PriorLevel::kDefault;
  data::PriorModel prior_model = data::PriorModel::kLayered;     // of the simulated prior (prior_models.hpp)
  synth::SceneFamily scene_family = synth::kDefaultSceneFamily;  // kMixed: drawn per scene
  double foliage_depth_m = 0;  // synth::LidarSettings::foliage_depth_m (0: returns on foliage's surface)
  data::ProtocolSettings protocol;
  data::CropMode crop = data::CropMode::kCentre;
};
Result<std::unique_ptr<SampleSource>> make_synthetic_source(const SyntheticSourceOptions& options);
std::string synthetic_frame_id(size_t index);

// Ground truth of the samples handed to the engine, filled by the harness; its lookup feeds the oracle.
class GroundTruthTable {
 public:
  void put(const std::string& id, const geometry::Pose& T);
  std::optional<geometry::Pose> get(const std::string& id) const;
  engines::GroundTruthLookup lookup() const {
    return [this](const std::string& id) { return get(id); };
  }

 private:
  mutable std::mutex mutex_;
  std::unordered_map<std::string, geometry::Pose> table_;
};

struct EvalOptions {
  int threads = 1;  // samples prepared and registered in parallel
  int batch = 1;    // inputs per register_batch call
  bool progress = false;
  geometry::SuccessThresholds thresholds;
  // Diagnostic only: hand each engine the ground truth as its initial guess (T_cam_cloud_init), which
  // measures what an engine's refinement does from the true pose (its bias), not the protocol's accuracy.
  bool init_from_ground_truth = false;
};

struct SampleRecord {
  std::string id, frame_id;
  geometry::PoseError error;
  // Predicted minus true camera centre, in the true camera's frame (x right, y down, z forward), m: tells a
  // slide along the optical axis (z) from a lateral one.
  Eigen::Vector3d centre_error_cam_m = Eigen::Vector3d::Zero();
  // Rotation error R_pred R_gt^T as an axis-angle vector in the true camera's frame, deg: its y component is
  // the heading error, x the pitch, z the roll; its norm is the geodesic RRE.
  Eigen::Vector3d rotation_error_cam_deg = Eigen::Vector3d::Zero();
  engines::RegistrationResult result;
  double latency_ms = 0;  // engine time per input (batch time / batch size)
};

struct EvalReport {
  std::string engine, data, prior;
  std::string scene;  // the source's scene_label() (synthetic: the family), empty for recorded data
  geometry::ErrorSummary summary;
  double latency_ms_median = 0, latency_ms_p95 = 0;
  int engine_errors = 0;  // inputs the engine answered with an error (counted as failures, pose = identity)
  double confident_percent = 0;
  // The flag's two errors, in % of all samples and of the successes: a failure called confident (the worst
  // answer a client can get), a success not called confident.
  double confidently_wrong_percent = 0, successes_not_confident_percent = 0;
  std::map<std::string, int> uncertain_reasons;  // not-confident samples by engines::uncertain_reason_name
  std::vector<SampleRecord> records;             // in sample order
};

Result<EvalReport> evaluate(const engines::Engine& engine, const SampleSource& source,
                            GroundTruthTable& ground_truth, const EvalOptions& options);

// Linear-interpolated percentile (numpy's default), q in [0, 100].
double percentile(std::vector<double> values, double q);

std::string format_table(const EvalReport& report);
std::string report_json(const EvalReport& report);  // the fields of `i2p-eval --json`
Status write_json(const std::filesystem::path& path, const EvalReport& report);
// One row per sample (`i2p-eval --csv`); the last column, diagnostics, holds the engine's named figures
// (RegistrationResult::diagnostics) as "name=value;name=value", empty when it gave none.
Status write_csv(const std::filesystem::path& path, const EvalReport& report);

}  // namespace i2p::eval
