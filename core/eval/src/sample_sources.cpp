#include <cstdio>
#include <deque>
#include <future>
#include <map>
#include <stdexcept>
#include <string>

#include "i2p/common/hash.hpp"
#include "i2p/common/named_enum.hpp"
#include "i2p/data/kitti.hpp"
#include "i2p/data/random.hpp"
#include "i2p/eval/harness.hpp"
#include "i2p/synth/generator.hpp"

namespace i2p::eval {

Result<PriorSource> parse_prior_source(const std::string& name) {
  static constexpr std::array<EnumName<PriorSource>, 3> kNames = {
      {{PriorSource::kSimulated, "simulated"}, {PriorSource::kNpy, "npy"}, {PriorSource::kNone, "none"}}};
  return parse_enum(name, kNames, "--prior");
}

namespace {

// The basis the evaluation's frame seeds have always used (FNV's basis with its last decimal digit lost).
// Kept so that every published sample (BENCHMARK.md) is drawn again as it was; changing it redraws them all.
constexpr std::uint64_t kFrameSeedBasis = 1469598103934665603ull;

// A frame's seed from its id, so that a frame's samples do not depend on which frames are selected.
std::uint64_t hash_id(const std::string& s) { return fnv1a_64(s, kFrameSeedBasis); }

using FramePtr = std::shared_ptr<const data::ProtocolFrame>;

// A frame of one scan from a camera-LiDAR rig: the scanner's origin in the camera frame is the translation of
// the rig's T_cam_velo, and its highest beam's elevation the sensor's (every sample of the frame carries
// both).
FramePtr rig_frame(data::ProtocolFrame frame, const geometry::Pose& T_cam_velo, double top_elevation_deg) {
  frame.scanner_origin_cam_m = T_cam_velo.translation_m();
  frame.scanner_top_elevation_deg = top_elevation_deg;
  return std::make_shared<const data::ProtocolFrame>(std::move(frame));
}

// A source of frames, each perturbed `perturbations` times: sample i is perturbation i % P of frame i / P.
// Frames are loaded once and shared by their perturbations; a small window of recent frames is kept.
class FrameSampleSource : public SampleSource {
 public:
  FrameSampleSource(int perturbations, std::uint64_t seed, data::ProtocolSettings protocol,
                    data::CropMode crop)
      : perturbations_(perturbations), seed_(seed), protocol_(protocol), crop_(crop) {}

  size_t size() const override { return frame_count() * static_cast<size_t>(perturbations_); }

  Result<data::Sample> sample(size_t index) const override {
    const size_t f = index / static_cast<size_t>(perturbations_);
    const auto p = static_cast<std::uint64_t>(index % static_cast<size_t>(perturbations_));
    auto frame = frame_at(f);
    if (!frame) return frame.error();
    const std::string& id = (*frame)->id;
    // Seeded by the frame's id, so a frame's samples do not depend on which other frames are selected.
    auto s = data::make_sample(**frame, protocol_, crop_, data::derive_seed(seed_, {hash_id(id), p}));
    if (!s) return s.error();
    s->input.id = id + "#" + std::to_string(p);
    return s;
  }

 protected:
  virtual size_t frame_count() const = 0;
  virtual Result<FramePtr> load_frame(size_t f) const = 0;
  std::uint64_t seed() const { return seed_; }
  const data::ProtocolSettings& protocol() const { return protocol_; }

 private:
  Result<FramePtr> frame_at(size_t f) const {
    std::shared_future<Result<FramePtr>> fut;
    bool load = false;
    std::promise<Result<FramePtr>> promise;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      auto it = cache_.find(f);
      if (it != cache_.end()) {
        fut = it->second;
      } else {
        fut = promise.get_future().share();
        cache_.emplace(f, fut);
        order_.push_back(f);
        if (order_.size() > kCacheFrames) {
          cache_.erase(order_.front());
          order_.pop_front();
        }
        load = true;
      }
    }
    if (load) promise.set_value(load_frame(f));
    return fut.get();
  }

  static constexpr size_t kCacheFrames = 16;
  int perturbations_;
  std::uint64_t seed_;
  data::ProtocolSettings protocol_;
  data::CropMode crop_;
  mutable std::mutex mutex_;
  mutable std::map<size_t, std::shared_future<Result<FramePtr>>> cache_;
  mutable std::deque<size_t> order_;
};

std::string level_name(data::PriorLevel level) {
  return level == data::PriorLevel::kPoor ? "poor" : "default";
}

// A prior for a frame: simulated from its LiDAR (camera frame), or read from the files beside the data.
Result<data::DepthPrior> frame_prior(PriorSource kind, const data::PointCloud& cloud_cam,
                                     const data::ImageRgb8& image, const geometry::PinholeCamera& camera,
                                     data::PriorLevel level, data::PriorModel model,
                                     data::ConfidenceKind npy_kind, const std::filesystem::path& depth_npy,
                                     const std::filesystem::path& confidence_npy, const std::string& id,
                                     std::uint64_t seed) {
  if (kind == PriorSource::kNone) return data::DepthPrior{};
  if (kind == PriorSource::kSimulated)
    return data::simulate_prior_model(model, data::densify_depth(data::sparse_lidar_depth(cloud_cam, camera)),
                                      level, seed)
        .prior;
  auto loaded = data::load_depth_prior_npy(depth_npy, confidence_npy, npy_kind);
  if (!loaded) return Error{loaded.error().code, "--prior npy, frame " + id + ": " + loaded.error().message};
  if (loaded->width() != image.width || loaded->height() != image.height)
    return invalid_argument("--prior npy, frame " + id + ": depth map is " + std::to_string(loaded->width()) +
                            "x" + std::to_string(loaded->height()) + ", image is " +
                            std::to_string(image.width) + "x" + std::to_string(image.height));
  return std::move(*loaded);
}

// "simulated layered (default) from LiDAR": every table says which model and level made a simulated prior.
std::string simulated_text(data::PriorModel model, data::PriorLevel level) {
  return "simulated " + data::prior_model_name(model) + " (" + level_name(level) + ")";
}

std::string prior_text(PriorSource kind, data::PriorLevel level, data::PriorModel model,
                       data::ConfidenceKind npy_kind) {
  switch (kind) {
    case PriorSource::kSimulated:
      return simulated_text(model, level) + " from LiDAR";
    case PriorSource::kNpy:
      return npy_kind == data::ConfidenceKind::kUniDepthUncertainty ? "npy (uncertainty)"
                                                                    : "npy (confidence)";
    case PriorSource::kNone:
      return "none";
  }
  return "";
}

class KittiSource final : public FrameSampleSource {
 public:
  KittiSource(data::KittiDataset ds, KittiSourceOptions o)
      : FrameSampleSource(o.perturbations, o.seed, o.protocol, o.crop),
        ds_(std::move(ds)),
        o_(std::move(o)) {}

  std::string data_name() const override {
    return ds_.layout() == data::KittiLayout::kObject ? "kitti" : "kitti-odometry";
  }
  std::string prior_label() const override {
    return prior_text(o_.prior, o_.prior_level, o_.prior_model, o_.npy_confidence_kind);
  }

 protected:
  size_t frame_count() const override { return ds_.frames().size(); }

  Result<FramePtr> load_frame(size_t f) const override {
    const auto& ref = ds_.frames()[f];
    auto kf = data::KittiDataset::load(ref);
    if (!kf) return kf.error();
    const data::PointCloud cloud_cam{kf->T_cam_velo.apply(kf->cloud_velo.xyz_m), kf->cloud_velo.intensity};
    auto prior = frame_prior(o_.prior, cloud_cam, kf->image, kf->camera, o_.prior_level, o_.prior_model,
                             o_.npy_confidence_kind, ref.depth_npy, ref.confidence_npy, ref.id,
                             data::derive_seed(seed(), {hash_id(ref.id), 0xD397Full}));
    if (!prior) return prior.error();
    return rig_frame(data::make_protocol_frame(ref.id, std::move(kf->image), kf->camera, std::move(*prior),
                                               cloud_cam, protocol()),
                     kf->T_cam_velo, data::kKittiScannerTopElevationDeg);
  }

 private:
  data::KittiDataset ds_;
  KittiSourceOptions o_;
};

class NuscenesSource final : public FrameSampleSource {
 public:
  NuscenesSource(data::NuscenesDataset ds, NuscenesSourceOptions o)
      : FrameSampleSource(o.perturbations, o.seed, o.protocol, o.crop),
        ds_(std::move(ds)),
        o_(std::move(o)) {}
  std::string data_name() const override { return "nuscenes"; }
  std::string prior_label() const override {
    return prior_text(o_.prior, o_.prior_level, o_.prior_model, o_.npy_confidence_kind);
  }

 protected:
  size_t frame_count() const override { return ds_.samples().size(); }
  Result<FramePtr> load_frame(size_t f) const override {
    const auto& ref = ds_.samples()[f];
    auto nf = ds_.load(ref);
    if (!nf) return nf.error();
    const data::PointCloud cloud_cam{nf->T_cam_lidar.apply(nf->cloud_lidar.xyz_m), nf->cloud_lidar.intensity};
    auto prior = frame_prior(o_.prior, cloud_cam, nf->image, nf->camera, o_.prior_level, o_.prior_model,
                             o_.npy_confidence_kind, ref.depth_npy, ref.confidence_npy, ref.sample_token,
                             data::derive_seed(seed(), {hash_id(ref.sample_token), 0xD397Full}));
    if (!prior) return prior.error();
    auto frame = data::make_protocol_frame(ref.sample_token, std::move(nf->image), nf->camera,
                                           std::move(*prior), cloud_cam, protocol());
    frame.diagnostics = {{"sweeps", nf->sweeps_used}, {"sweeps_requested", nf->sweeps_requested}};
    // A merged cloud was taken from several places along the drive: it has no one scanner origin.
    if (nf->sweeps_used > 1) return std::make_shared<const data::ProtocolFrame>(std::move(frame));
    return rig_frame(std::move(frame), nf->T_cam_lidar, data::kNuscenesScannerTopElevationDeg);
  }

 private:
  data::NuscenesDataset ds_;
  NuscenesSourceOptions o_;
};

class SyntheticSource final : public FrameSampleSource {
 public:
  explicit SyntheticSource(SyntheticSourceOptions o)
      : FrameSampleSource(o.perturbations, o.seed, o.protocol, o.crop), o_(std::move(o)) {}
  SyntheticSource(SyntheticSourceOptions o, std::vector<size_t> scenes) : SyntheticSource(std::move(o)) {
    scenes_ = std::move(scenes);
  }
  std::string data_name() const override { return "synthetic"; }
  std::string scene_label() const override {
    std::string label = synth::scene_family_name(o_.scene_family);
    if (o_.foliage_depth_m > 0) {
      char depth[32];
      std::snprintf(depth, sizeof depth, ", foliage %g m", o_.foliage_depth_m);
      label += depth;
    }
    return label;
  }
  std::string prior_label() const override {
    return o_.prior == PriorSource::kNone ? "none" : simulated_text(o_.prior_model, o_.prior_level);
  }

 protected:
  size_t frame_count() const override {
    return scenes_.empty() ? static_cast<size_t>(o_.count) : scenes_.size();
  }
  Result<FramePtr> load_frame(size_t k) const override {
    const size_t f = scenes_.empty() ? k : scenes_[k];
    synth::SynthSettings settings;
    settings.prior_level = o_.prior_level;
    settings.prior_model = o_.prior_model;
    settings.scene_family = o_.scene_family;
    settings.lidar.foliage_depth_m = o_.foliage_depth_m;
    // Scene f of seed S is scene f of `i2p-synth --seed S`.
    auto frame =
        synth::make_synthetic_frame(data::derive_seed(seed(), {static_cast<std::uint64_t>(f)}), settings);
    const data::PointCloud cloud_cam{frame.T_cam_velo.apply(frame.cloud_velo.xyz_m),
                                     frame.cloud_velo.intensity};
    data::DepthPrior prior =
        o_.prior == PriorSource::kNone ? data::DepthPrior{} : std::move(frame.prior.prior);
    auto pf = data::make_protocol_frame(synthetic_frame_id(f), std::move(frame.image), frame.camera,
                                        std::move(prior), cloud_cam, protocol());
    pf.diagnostics.push_back({"scene_" + frame.info.family, 1.0});  // the drawn family (under mixed)
    return rig_frame(std::move(pf), frame.T_cam_velo, settings.lidar.upper_top_deg);
  }

 private:
  SyntheticSourceOptions o_;
  std::vector<size_t> scenes_;  // the selected scene indices (empty: 0..count-1)
};

}  // namespace

Result<std::unique_ptr<SampleSource>> make_kitti_source(const KittiSourceOptions& o) {
  if (o.perturbations < 1) return invalid_argument("--perturbations must be at least 1");
  if (auto st = o.protocol.validate(); !st) return st.error();
  auto ds = data::KittiDataset::open(o.root);
  if (!ds) return ds.error();
  if (!o.sequences.empty())
    if (auto st = ds->select_sequences(o.sequences); !st) return st.error();
  if (!o.frames.empty())
    if (auto st = ds->select(o.frames); !st) return st.error();
  return std::unique_ptr<SampleSource>(std::make_unique<KittiSource>(std::move(*ds), o));
}

Result<std::unique_ptr<SampleSource>> make_nuscenes_source(const NuscenesSourceOptions& o) {
  if (o.perturbations < 1) return invalid_argument("--perturbations must be at least 1");
  if (auto st = o.protocol.validate(); !st) return st.error();
  auto ds = data::NuscenesDataset::open(o.root, o.dataset);
  if (!ds) return ds.error();
  if (!o.frames.empty())
    if (auto st = ds->select(o.frames); !st) return st.error();
  return std::unique_ptr<SampleSource>(std::make_unique<NuscenesSource>(std::move(*ds), o));
}

std::string synthetic_frame_id(size_t index) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "%06zu", index);
  return buf;
}

Result<std::unique_ptr<SampleSource>> make_synthetic_source(const SyntheticSourceOptions& o) {
  if (o.count < 1) return invalid_argument("--count must be at least 1 with --data synthetic");
  if (o.perturbations < 1) return invalid_argument("--perturbations must be at least 1");
  if (o.prior == PriorSource::kNpy)
    return invalid_argument(
        "--prior npy needs files: write them with i2p-synth --out DIR and use --data kitti --root DIR");
  if (auto st = o.protocol.validate(); !st) return st.error();
  std::vector<size_t> scenes;
  for (const auto& id : o.frames) {
    // A scene's samples do not depend on the selection (they are seeded by its id), so scene 98 of --seed 7
    // selected alone is the 000098 row of the whole run.
    size_t used = 0;
    long long k = -1;
    try {
      k = std::stoll(id, &used);
    } catch (const std::exception&) {
    }
    if (used != id.size() || k < 0 || k >= o.count)
      return invalid_argument("--frames: '" + id + "' is not a synthetic scene id of this run (000000.." +
                              synthetic_frame_id(static_cast<size_t>(o.count - 1)) + " with --count " +
                              std::to_string(o.count) + ")");
    scenes.push_back(static_cast<size_t>(k));
  }
  return std::unique_ptr<SampleSource>(std::make_unique<SyntheticSource>(o, std::move(scenes)));
}

}  // namespace i2p::eval
