// One interface for every registration engine: a batch of inputs in, one result per input out.
#pragma once

#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "i2p/common/result.hpp"
#include "i2p/data/protocol.hpp"
#include "i2p/geometry/pose.hpp"

namespace i2p::engines {

struct StageTiming {
  std::string stage;  // e.g. "global_search"
  double us = 0;      // microseconds
};

// Names of RegistrationResult::diagnostics that more than one layer reads (the server's metrics among them).
inline constexpr const char* kDiagnosticPriorPixelNoise = "prior_pixel_noise_log";  // surface_lifting.hpp
inline constexpr const char* kDiagnosticPriorSmoothed = "prior_smoothed";  // 1: the lifting smoothed it

// Why a result is not confident. The names (uncertain_reason_name) are API: the gRPC response's
// uncertain_reason, the eval CSV's column and the i2p_uncertain_total metric's label carry them.
enum class UncertainReason {
  kNone,                // confident
  kNotConfident,        // the engine gave no reason (its own score is below its threshold)
  kEngineError,         // the input failed (status)
  kTooFewPoints,        // too few cloud, surface or tested points to judge
  kPriorDisagrees,      // the depth prior does not agree with the pose well enough (geometric's flag)
  kAmbiguousAlongAxis,  // the pose slid metres along the camera's axis agrees as well (a corridor)
};
// "" for kNone, else e.g. "ambiguous_along_axis".
const char* uncertain_reason_name(UncertainReason reason);

struct RegistrationResult {
  Status status;               // per-input failure (the rest of the batch is unaffected)
  geometry::Pose T_cam_cloud;  // maps the input cloud into the camera frame
  double fitness = 0;          // engine-defined agreement in [0, 1] (e.g. inlier share)
  int iterations = 0;
  bool confident = false;  // false when the result is probably wrong
  // Set by engines that know why they are not confident; read it through uncertain_reason() below.
  UncertainReason reason = UncertainReason::kNone;
  // The depth prior's agreement with the pose in [0, 1] (verification.hpp: the share of the cloud's visible
  // points whose depth agrees with the prior), the figure `confident` is based on; absent for engines whose
  // flag is not (pcl-fpfh, identity, oracle). geometric corrects the prior by its estimated scale first.
  std::optional<double> agreement;
  std::vector<StageTiming> stages;
  // Engine-defined named figures for diagnosis and tuning: geometric's prior_pixel_noise_log and
  // prior_smoothed on every result that got as far as the lifting (surface_lifting.hpp), and its
  // confident-flag features with GeometricSettings::record_flag_features.
  std::vector<std::pair<std::string, double>> diagnostics;
};

// The result's reason: kNone when confident, else the engine's reason, kEngineError for a failed input, or
// kNotConfident when the engine gave none.
UncertainReason uncertain_reason(const RegistrationResult& result);

class Engine {
 public:
  virtual ~Engine() = default;
  virtual std::string name() const = 0;
  // Must be safe to call concurrently from several threads (execution lanes).
  // Returns exactly batch.size() results, in order.
  virtual std::vector<RegistrationResult> register_batch(
      std::span<const data::RegistrationInput* const> batch) const = 0;
};

// An engine that registers the inputs of a batch one after the other. An input whose cloud holds a non-finite
// coordinate is INVALID_ARGUMENT (require_finite_cloud) before register_one sees it; an exception thrown for
// one input becomes that input's INTERNAL error (never an escape); the others are unaffected.
class SequentialEngine : public Engine {
 public:
  std::vector<RegistrationResult> register_batch(
      std::span<const data::RegistrationInput* const> batch) const final;

 protected:
  virtual RegistrationResult register_one(const data::RegistrationInput& input) const = 0;
};

// INVALID_ARGUMENT naming the first cloud point with a NaN or infinite coordinate.
Status require_finite_cloud(const data::RegistrationInput& input, const std::string& engine);
// INVALID_ARGUMENT unless the input carries a depth prior of its image's size (for engines that lift the
// prior).
Status require_prior(const data::RegistrationInput& input, const std::string& engine);

// Ground truth by input id, known only to an evaluation harness; only the oracle engine uses it.
using GroundTruthLookup = std::function<std::optional<geometry::Pose>(const std::string& input_id)>;

struct EngineOptions {
  std::string checkpoint;   // engines with weights (dpa)
  bool ransac_pnp = false;  // dpa: final pose by OpenCV solvePnPRansac on the network's correspondences
  GroundTruthLookup ground_truth;  // oracle
  // Engine settings as "key=value" overrides of its defaults (geometric: the fields of GeometricSettings).
  // An unknown key, a bad value or settings for an engine that has none are INVALID_ARGUMENT.
  std::vector<std::string> settings;
};

// Engines known to this build: "geometric", "pcl-fpfh", "dpa" (needs a checkpoint), "identity", "oracle".
std::vector<std::string> engine_names();
Result<std::unique_ptr<Engine>> make_engine(const std::string& name, const EngineOptions& options);

}  // namespace i2p::engines
