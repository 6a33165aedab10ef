// Engines that prove the harness: identity (returns the identity pose) and oracle (returns the ground truth).
#include <algorithm>
#include <array>

#include "i2p/common/named_enum.hpp"
#if I2P_WITH_MODEL
#include "i2p/engines/dpa_engine.hpp"
#endif
#include "i2p/engines/engine.hpp"
#include "i2p/engines/geometric_engine.hpp"
#include "i2p/engines/pcl_fpfh_engine.hpp"

namespace i2p::engines {

namespace {

class IdentityEngine final : public Engine {
 public:
  std::string name() const override { return "identity"; }
  std::vector<RegistrationResult> register_batch(
      std::span<const data::RegistrationInput* const> batch) const override {
    std::vector<RegistrationResult> out(batch.size());
    for (size_t i = 0; i < batch.size(); ++i)
      out[i].T_cam_cloud = batch[i]->T_cam_cloud_init.value_or(geometry::Pose{});
    return out;
  }
};

class OracleEngine final : public Engine {
 public:
  explicit OracleEngine(GroundTruthLookup gt) : gt_(std::move(gt)) {}
  std::string name() const override { return "oracle"; }
  std::vector<RegistrationResult> register_batch(
      std::span<const data::RegistrationInput* const> batch) const override {
    std::vector<RegistrationResult> out(batch.size());
    for (size_t i = 0; i < batch.size(); ++i) {
      if (auto T = gt_(batch[i]->id)) {
        out[i].T_cam_cloud = *T;
        out[i].fitness = 1.0;
        out[i].confident = true;
      } else {
        out[i].status = not_found("oracle: no ground truth for input '" + batch[i]->id + "'");
      }
    }
    return out;
  }

 private:
  GroundTruthLookup gt_;
};

}  // namespace

const char* uncertain_reason_name(UncertainReason reason) {
  static constexpr std::array<EnumName<UncertainReason>, 6> kNames{{
      {UncertainReason::kNone, ""},
      {UncertainReason::kNotConfident, "not_confident"},
      {UncertainReason::kEngineError, "engine_error"},
      {UncertainReason::kTooFewPoints, "too_few_points"},
      {UncertainReason::kPriorDisagrees, "prior_disagrees"},
      {UncertainReason::kAmbiguousAlongAxis, "ambiguous_along_axis"},
  }};
  return enum_name(reason, kNames);
}

UncertainReason uncertain_reason(const RegistrationResult& r) {
  if (r.confident) return UncertainReason::kNone;
  if (!r.status.ok()) return UncertainReason::kEngineError;
  return r.reason == UncertainReason::kNone ? UncertainReason::kNotConfident : r.reason;
}

std::vector<RegistrationResult> SequentialEngine::register_batch(
    std::span<const data::RegistrationInput* const> batch) const {
  std::vector<RegistrationResult> out;
  out.reserve(batch.size());
  for (const auto* in : batch) {
    try {
      if (Status st = require_finite_cloud(*in, name()); !st.ok()) {
        RegistrationResult r;
        r.status = st;
        r.T_cam_cloud = in->T_cam_cloud_init.value_or(geometry::Pose{});
        out.push_back(r);
        continue;
      }
      out.push_back(register_one(*in));
    } catch (const std::exception& e) {
      RegistrationResult r;
      r.status = Error{ErrorCode::kInternal, name() + ": " + e.what()};
      out.push_back(r);
    }
  }
  return out;
}

Status require_finite_cloud(const data::RegistrationInput& in, const std::string& engine) {
  const auto& xyz = in.cloud.xyz_m;
  for (Eigen::Index i = 0; i < xyz.cols(); ++i)
    if (!xyz.col(i).allFinite())
      return invalid_argument(engine + ": cloud point " + std::to_string(i) + " has a non-finite coordinate");
  return {};
}

Status require_prior(const data::RegistrationInput& in, const std::string& engine) {
  if (in.prior.empty())
    return invalid_argument(engine + ": the engine needs a depth prior (depth_prior is empty)");
  if (in.prior.width() != in.image.width || in.prior.height() != in.image.height)
    return invalid_argument(engine + ": the depth prior is " + std::to_string(in.prior.width()) + "x" +
                            std::to_string(in.prior.height()) + ", the image " +
                            std::to_string(in.image.width) + "x" + std::to_string(in.image.height));
  return {};
}

std::vector<std::string> engine_names() { return {"geometric", "pcl-fpfh", "dpa", "identity", "oracle"}; }

Result<std::unique_ptr<Engine>> make_engine(const std::string& name, const EngineOptions& options) {
  if (name == "geometric") {
    auto gs = parse_geometric_settings(options.settings);
    if (!gs) return gs.error();
    return make_geometric_engine(*gs);
  }
  if (name == "dpa") {
#if !I2P_WITH_MODEL
    return Error{ErrorCode::kUnimplemented,
                 "engine 'dpa': this build has no LibTorch (built with I2P_WITH_MODEL=OFF)"};
#else
    DpaEngineOptions o;
    o.checkpoint = options.checkpoint;
    o.ransac_pnp = options.ransac_pnp;
    for (const auto& kv : options.settings) {
      // One setting: accept=better|always (external-coarse checkpoints, dpa_engine.hpp).
      if (kv == "accept=always")
        o.accept_always = true;
      else if (kv == "accept=better")
        o.accept_always = false;
      else
        return invalid_argument("engine 'dpa' setting '" + kv +
                                "': the only setting is accept=better|always");
    }
    return make_dpa_engine(o);
#endif
  }
  if (!options.settings.empty())
    return invalid_argument("engine '" + name + "' has no settings (got '" + options.settings.front() + "')");
  if (name == "pcl-fpfh") return make_pcl_fpfh_engine();
  if (name == "identity") return std::unique_ptr<Engine>(std::make_unique<IdentityEngine>());
  if (name == "oracle") {
    if (!options.ground_truth)
      return invalid_argument("engine 'oracle' needs ground truth, which only an evaluation harness has");
    return std::unique_ptr<Engine>(std::make_unique<OracleEngine>(options.ground_truth));
  }
  std::string known;
  for (const auto& n : engine_names()) known += (known.empty() ? "" : ", ") + n;
  return not_found("engine '" + name + "' is unknown (this build has: " + known + ")");
}

}  // namespace i2p::engines
