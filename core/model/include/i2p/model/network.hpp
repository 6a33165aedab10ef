// The whole DPA-I2P network (paper Fig. 1): image backbone + RMDE at four levels, point backbone, ICL's
// coarse pose branch, a query decoder whose stages use PVL and CQP (early stages) and end in a differentiable
// weighted PnP; the losses of Sec. III-E; batch preparation from plain arrays; checkpoints.
//
// Inputs are plain pointers (no dependency on the data layer), so the library builds with LibTorch and Eigen
// alone (e.g. against a CUDA LibTorch on a machine with no other package).
#pragma once

#include <torch/torch.h>

#include <array>
#include <cstdint>
#include <random>
#include <span>
#include <string>
#include <vector>

#include "i2p/common/result.hpp"
#include "i2p/geometry/camera.hpp"
#include "i2p/geometry/pose.hpp"
#include "i2p/model/backbones.hpp"
#include "i2p/model/config.hpp"
#include "i2p/model/modules.hpp"
#include "i2p/model/sample.hpp"

namespace i2p::model {

struct NetworkInputs {
  int64_t batch = 0;
  torch::Tensor image;       // [B, 3, H, W] float, ImageNet-normalised RGB
  torch::Tensor depth_m;     // [B, 1, H, W]
  torch::Tensor confidence;  // [B, 1, H, W]
  torch::Tensor K;           // [B, 3, 3] pixels at H x W
  std::array<PackedLevel, kLevels> levels;
  std::array<std::vector<int64_t>, kLevels> lengths;  // points of each sample per level
  std::array<torch::Tensor, kLevels> batch_index;     // [N_l] long: sample of each packed point
  std::array<torch::Tensor, kLevels> pad_index;       // [N_l] long: b * max_len + i in the padded layout
  std::array<int64_t, kLevels> max_len{};
  // [B, 4, 4] T_cam_cloud used as T_f when config.external_coarse (required then; ignored otherwise).
  torch::Tensor T_init;

  NetworkInputs to(const torch::Device& device) const;
};

// Checks every sample (sizes, finite intrinsics, at least one point) and builds the tensors on the CPU: the
// cloud sampled to config.num_points (repeating points when fewer), then the point pyramid. Deterministic in
// seed. INVALID_ARGUMENT naming the sample and the field otherwise.
Result<NetworkInputs> make_inputs(std::span<const SampleView> samples, const ModelConfig& config,
                                  std::uint64_t seed);

struct StageOutput {
  torch::Tensor T;            // [B, 4, 4] T-hat^l, T_cam_cloud after this stage's PnP
  torch::Tensor kp2d;         // [B, Q, 2] pixels at the input size
  torch::Tensor kp3d;         // [B, Q, 3] cloud frame, metres
  torch::Tensor weights;      // [B, Q] in (0, 1), the PnP weights
  torch::Tensor heat;         // [B, Q, H_l W_l] image-side heatmap H_I^l (rows sum to 1)
  torch::Tensor support;      // [B, H_l W_l] s^l in [0, 1] (undefined when the stage has no CQP)
  bool support_loss = false;  // stage in the early set E of Eq. (23)
  int level = 0;
};

struct NetworkOutputs {
  torch::Tensor T_coarse;  // [B, 4, 4] T_f: yaw-only from the coarse branch, or NetworkInputs::T_init
  torch::Tensor
      frustum_logits;  // [N_coarse_level] per packed point of the coarse level (undefined with T_init)
  std::vector<StageOutput> stages;
  const torch::Tensor& T_final() const { return stages.empty() ? T_coarse : stages.back().T; }
};

// One refinement stage of the query decoder (ICL's design as the paper describes it): self-attention, cross-
// attention to image tokens, self-attention, cross-attention to point tokens, feed-forward (pre-norm); then
// the 2D keypoints as the heatmap-weighted pixel grid (Eq. 20-21, with CQP's bias and pruning mask), the 3D
// keypoints as the softmax-weighted points, and a PnP weight per query.
struct DecoderStageOutput {
  torch::Tensor queries, heat, kp2d, kp3d, weights;
};
class DecoderStageImpl : public torch::nn::Module {
 public:
  // weight_bias: initial bias of the PnP weight logit (0: weights start at 0.5).
  DecoderStageImpl(int dim, int heads, int ffn_multiplier, double weight_bias = 0.0);
  // image_tokens [B, HW, C]; point_tokens [B, Np, C] with point_mask [B, Np] (true = real); points [B, Np,
  // 3]; grid [HW, 2] pixel coordinates of the image tokens; support [B, HW] or undefined; prune [B, HW] (true
  // = pruned) or undefined. anchor_image [B, Q, HW] and anchor_points [B, Q, Np]: additive logit biases
  // (undefined = none).
  DecoderStageOutput forward(const torch::Tensor& queries, const torch::Tensor& image_tokens,
                             const torch::Tensor& point_tokens, const torch::Tensor& point_mask,
                             const torch::Tensor& points, const torch::Tensor& grid,
                             const torch::Tensor& support, double beta, double eps,
                             const torch::Tensor& prune, const torch::Tensor& anchor_image = {},
                             const torch::Tensor& anchor_points = {});

 private:
  torch::nn::MultiheadAttention self1_{nullptr}, cross_image_{nullptr}, self2_{nullptr},
      cross_points_{nullptr};
  std::array<torch::nn::LayerNorm, 5> norms_{nullptr, nullptr, nullptr, nullptr, nullptr};
  torch::nn::Sequential ffn_{nullptr}, weight_head_{nullptr};
  torch::nn::Linear to_image_{nullptr}, to_points_{nullptr};
  double scale_;
};
TORCH_MODULE(DecoderStage);

class DpaNetImpl : public torch::nn::Module {
 public:
  explicit DpaNetImpl(const ModelConfig& config);
  // coarse_only: stop after the coarse branch (the paper's first training phase). With config.external_coarse
  // the coarse branch is skipped and T_f = inputs.T_init (std::invalid_argument when it is missing or its
  // batch size differs).
  NetworkOutputs forward(const NetworkInputs& inputs, bool coarse_only = false);
  const ModelConfig& config() const { return config_; }
  int64_t parameter_count() const;

 private:
  // ICL's coarse branch: sets out.T_coarse and out.frustum_logits (fuses the image into
  // pfeats[coarse_level]).
  void forward_coarse(const NetworkInputs& in, const std::array<torch::Tensor, kLevels>& feats,
                      std::array<torch::Tensor, kLevels>& pfeats, NetworkOutputs& out);

  ModelConfig config_;
  ResNetFpn image_{nullptr};
  KpFcnn points_{nullptr};
  std::array<Rmde, kLevels> rmde_{nullptr, nullptr, nullptr, nullptr};
  torch::nn::Linear global_{nullptr};
  torch::nn::Sequential coarse_head_{nullptr}, point_pe_{nullptr}, coarse_ffn_{nullptr};
  torch::nn::MultiheadAttention coarse_attention_{nullptr};
  torch::nn::LayerNorm coarse_norm1_{nullptr}, coarse_norm2_{nullptr};
  std::vector<Pvl> pvl_;
  std::vector<DecoderStage> stages_;
  torch::Tensor queries_;
  torch::Tensor gates_;  // [num_stages] external_coarse only: a_l of the gated update (network.cpp)
};
TORCH_MODULE(DpaNet);

// The coarse pose from a camera centre (x, z) on the ground plane (y = 0) and a heading unit vector (h_x,
// h_z) = the camera's forward axis in the cloud frame: T_cloud_cam = [R_y(psi) | (x, 0, z)], sin psi = h_x,
// cos psi = h_z; returns T_cam_cloud [B, 4, 4].
torch::Tensor coarse_pose(const torch::Tensor& centre_xz, const torch::Tensor& heading_xz);

struct LossTerms {
  torch::Tensor total;  // scalar, differentiable
  double coarse = 0, refine = 0, support = 0, frustum = 0,
         reproj = 0;  // batch means of each term (before weights)
};
// Eq. (24): lambda_c L_pose(T_f) + lambda_p sum_l omega_l L_pose(T^l) + lambda_s L_sup, plus lambda_frustum
// times the coarse branch's in-frustum binary cross-entropy (labels from projecting the coarse level's points
// under T_gt; skipped when the branch did not run), plus lambda_reproj times the correspondences'
// reprojection term (config.hpp). T_gt [B, 4, 4] T_cam_cloud.
LossTerms compute_loss(const NetworkOutputs& outputs, const NetworkInputs& inputs, const torch::Tensor& T_gt,
                       const ModelConfig& config);

// A training start for external_coarse: the camera of T_cam_cloud moved by Gaussian noise on the cloud's
// axes (init_noise_ground_m on x and z, init_noise_height_m on y) and turned about its own centre (yaw about
// the cloud's y axis by init_noise_yaw_deg, pitch and roll about its own x and z by init_noise_tilt_deg).
geometry::Pose perturb_start(const geometry::Pose& T_cam_cloud, const ModelConfig& config,
                             std::mt19937_64& rng);

// [B, 4, 4] <-> poses.
geometry::Pose pose_from_tensor(const torch::Tensor& T4x4);
torch::Tensor poses_to_tensor(std::span<const geometry::Pose> poses);

struct CheckpointInfo {
  int64_t epoch = 0;
  std::string data;  // what the weights were trained on, e.g. "synthetic --seed 1 --count 200"
};
// The network's parameters and buffers, its configuration (ModelConfig::to_text) and the info, in one file
// (LibTorch's serialize archive).
Status save_checkpoint(DpaNet& net, const std::string& path, const CheckpointInfo& info);
Result<DpaNet> load_checkpoint(const std::string& path, const torch::Device& device,
                               CheckpointInfo* info = nullptr);

}  // namespace i2p::model
