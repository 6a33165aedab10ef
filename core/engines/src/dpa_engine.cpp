#include "i2p/engines/dpa_engine.hpp"

#include <chrono>
#include <opencv2/calib3d.hpp>

#include "i2p/common/hash.hpp"
#include "i2p/engines/geometric_engine.hpp"
#include "i2p/model/network.hpp"

namespace i2p::engines {

namespace {

using Clock = std::chrono::steady_clock;
double us_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
}

class DpaEngine final : public Engine {
 public:
  DpaEngine(model::DpaNet net, DpaEngineOptions options)
      : net_(std::move(net)), options_(std::move(options)) {
    net_->eval();
    if (net_->config().external_coarse) start_ = make_geometric_engine();
  }
  std::string name() const override { return "dpa"; }

  std::vector<RegistrationResult> register_batch(
      std::span<const data::RegistrationInput* const> batch) const override {
    std::vector<RegistrationResult> results(batch.size());
    const model::ModelConfig& c = net_->config();
    std::vector<model::SampleView> views;
    std::vector<size_t> slot;  // result index of each view
    for (size_t i = 0; i < batch.size(); ++i) {
      const data::RegistrationInput& in = *batch[i];
      if (in.image.width != c.image_width || in.image.height != c.image_height) {
        results[i].status =
            invalid_argument("image: " + std::to_string(in.image.width) + "x" +
                             std::to_string(in.image.height) + ", engine 'dpa' expects the checkpoint's " +
                             std::to_string(c.image_width) + "x" + std::to_string(c.image_height));
        continue;
      }
      if (in.cloud.size() == 0) {
        results[i].status = invalid_argument("cloud: no points");
        continue;
      }
      views.push_back(sample_view(in));
      views.back().sampling_key = fnv1a_64(in.id);  // the same request gives the same pose in any batch
      slot.push_back(i);
    }
    // External coarse pose: the geometric engine's result for each input (its failures are the input's).
    std::vector<RegistrationResult> starts;
    double start_us = 0;
    if (start_ && !views.empty()) {
      const auto ts = Clock::now();
      std::vector<const data::RegistrationInput*> sub;
      for (size_t s : slot) sub.push_back(batch[s]);
      auto got = start_->register_batch(sub);
      start_us = us_since(ts) / static_cast<double>(sub.size());
      std::vector<model::SampleView> kept_views;
      std::vector<size_t> kept_slot;
      for (size_t v = 0; v < got.size(); ++v) {
        if (!got[v].status) {
          results[slot[v]].status = got[v].status;
          continue;
        }
        kept_views.push_back(views[v]);
        kept_slot.push_back(slot[v]);
        starts.push_back(std::move(got[v]));
      }
      views = std::move(kept_views);
      slot = std::move(kept_slot);
    }
    if (views.empty()) return results;
    try {
      c10::InferenceMode guard;
      const auto t0 = Clock::now();
      auto inputs = model::make_inputs(views, c, options_.seed);
      if (!inputs) {
        for (size_t s : slot) results[s].status = inputs.error();
        return results;
      }
      if (start_) {
        std::vector<geometry::Pose> init;
        for (const auto& r : starts) init.push_back(r.T_cam_cloud);
        inputs->T_init = model::poses_to_tensor(init);
      }
      const double prepare_us = us_since(t0) / static_cast<double>(views.size());
      const auto t1 = Clock::now();
      auto out = net_->forward(*inputs);
      const double network_us = us_since(t1) / static_cast<double>(views.size());
      const auto& last = out.stages.back();
      auto T = out.T_final().to(torch::kCPU, torch::kDouble);
      torch::Tensor kp2d, kp3d, K;  // only the RANSAC re-solve reads the correspondences
      if (options_.ransac_pnp) {
        kp2d = last.kp2d.to(torch::kCPU, torch::kDouble);
        kp3d = last.kp3d.to(torch::kCPU, torch::kDouble);
        K = inputs->K.to(torch::kDouble);
      }
      for (size_t v = 0; v < views.size(); ++v) {
        RegistrationResult& r = results[slot[v]];
        const auto b = static_cast<int64_t>(v);
        geometry::Pose pose = model::pose_from_tensor(T[b]);
        r.stages = {{"prepare", prepare_us}, {"network", network_us}};
        if (start_) r.stages.insert(r.stages.begin(), {"geometric_start", start_us});
        if (options_.ransac_pnp) {
          const auto t2 = Clock::now();
          // The re-solved pose replaces the network's only when the independent check prefers it (EPnP on
          // poor correspondences can return anything, e.g. translations of 1e10 m).
          if (auto refined = ransac_pnp(kp3d[b], kp2d[b], K[b]))
            if (prior_agreement(*batch[slot[v]], *refined).share >
                prior_agreement(*batch[slot[v]], pose).share)
              pose = *refined;
          r.stages.push_back({"ransac_pnp", us_since(t2)});
        }
        r.iterations = c.num_stages;
        if (start_) {
          // Hybrid: keep the geometric start unless the independent check prefers the refinement; the
          // geometric engine's calibrated flag stays the flag (the accepted pose agrees at least as well).
          const RegistrationResult& st = starts[v];
          const double a_net =
              pose.translation_m().allFinite() ? prior_agreement(*batch[slot[v]], pose).share : -1.0;
          const double a_start =
              options_.accept_always ? -1.0 : prior_agreement(*batch[slot[v]], st.T_cam_cloud).share;
          const bool take = options_.accept_always || a_net > a_start;
          r.T_cam_cloud = take ? pose : st.T_cam_cloud;
          r.fitness = std::max(0.0, take ? a_net : a_start);
          r.iterations += st.iterations;
          r.confident = st.confident && r.T_cam_cloud.translation_m().allFinite();
          r.agreement = take ? std::optional<double>(std::max(0.0, a_net)) : st.agreement;
          continue;
        }
        r.T_cam_cloud = pose;
        const PriorAgreement agree = prior_agreement(*batch[slot[v]], pose);
        r.fitness = agree.share;
        r.agreement = agree.share;
        r.confident = agree.share >= options_.min_agreement && agree.tested >= options_.min_points &&
                      pose.translation_m().allFinite();
      }
    } catch (const std::exception& e) {
      for (size_t s : slot)
        results[s].status = Error{ErrorCode::kInternal, std::string("engine 'dpa': ") + e.what()};
    }
    return results;
  }

 private:
  std::optional<geometry::Pose> ransac_pnp(const torch::Tensor& X, const torch::Tensor& u,
                                           const torch::Tensor& K) const {
    std::vector<cv::Point3d> obj;
    std::vector<cv::Point2d> img;
    auto Xa = X.accessor<double, 2>();
    auto ua = u.accessor<double, 2>();
    for (int64_t q = 0; q < X.size(0); ++q) {
      obj.emplace_back(Xa[q][0], Xa[q][1], Xa[q][2]);
      img.emplace_back(ua[q][0], ua[q][1]);
    }
    auto Ka = K.accessor<double, 2>();
    cv::Matx33d Kcv(Ka[0][0], 0, Ka[0][2], 0, Ka[1][1], Ka[1][2], 0, 0, 1);
    cv::Vec3d rvec, tvec;
    std::vector<int> inliers;
    if (!cv::solvePnPRansac(obj, img, Kcv, cv::noArray(), rvec, tvec, false, 500,
                            static_cast<float>(options_.inlier_px), 0.99, inliers, cv::SOLVEPNP_EPNP) ||
        inliers.size() < 6)
      return std::nullopt;
    const Eigen::Vector3d aa(rvec[0], rvec[1], rvec[2]);
    return geometry::Pose::from_axis_angle(aa, Eigen::Vector3d(tvec[0], tvec[1], tvec[2]));
  }

  mutable model::DpaNet
      net_;  // forward() is not const in LibTorch; eval mode + inference mode make it read-only
  DpaEngineOptions options_;
  std::unique_ptr<Engine> start_;  // the geometric engine, for external-coarse checkpoints
};

}  // namespace

model::SampleView sample_view(const data::RegistrationInput& input) {
  model::SampleView v;
  v.rgb = input.image.rgb.data();
  v.camera = input.camera;
  if (!input.prior.empty() && input.prior.width() == input.image.width &&
      input.prior.height() == input.image.height) {
    v.depth_m = input.prior->depth_m.values.data();
    v.confidence = input.prior->confidence.values.data();
  }
  v.xyz = input.cloud.xyz_m.data();
  v.num_points = static_cast<size_t>(input.cloud.size());
  v.point_stride = 3;
  return v;
}

Result<std::unique_ptr<Engine>> make_dpa_engine(const DpaEngineOptions& options) {
  if (options.checkpoint.empty())
    return invalid_argument("engine 'dpa' needs weights: pass --checkpoint FILE (written by i2p-train)");
  if (options.threads > 0) torch::set_num_threads(options.threads);
  auto net = model::load_checkpoint(options.checkpoint, torch::kCPU);
  if (!net) return net.error();
  return std::unique_ptr<Engine>(std::make_unique<DpaEngine>(std::move(*net), options));
}

}  // namespace i2p::engines
