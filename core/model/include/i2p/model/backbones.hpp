// The two feature extractors of DPA-I2P (paper IV-A):
//   ResNetFpn: 4-stage ResNet (basic blocks) + FPN, feature_dim channels at strides 4, 8, 16, 32;
//   KpFcnn:    4-stage KPFCNN with rigid KPConv kernels (Thomas et al., ICCV 2019) on a point pyramid, plus a
//              top-down path (nearest-parent upsampling) giving feature_dim channels on every level.
#pragma once

#include <torch/torch.h>

#include <array>

#include "i2p/model/config.hpp"

namespace i2p::model {

class ResNetFpnImpl : public torch::nn::Module {
 public:
  explicit ResNetFpnImpl(const ModelConfig& config);
  // image [B, 3, H, W] (normalised) -> 4 maps [B, C, H / 2^(l+2), W / 2^(l+2)], l = 0 finest.
  std::array<torch::Tensor, kLevels> forward(const torch::Tensor& image);

 private:
  torch::nn::Sequential stem_{nullptr};
  std::array<torch::nn::Sequential, kLevels> stages_{nullptr, nullptr, nullptr, nullptr};
  std::array<torch::nn::Conv2d, kLevels> lateral_{nullptr, nullptr, nullptr, nullptr},
      smooth_{nullptr, nullptr, nullptr, nullptr};
};
TORCH_MODULE(ResNetFpn);

// Rigid kernel point convolution: out_i = sum_k sum_j h(y_j - x_i, k) W_k f_j / |N(i)|, with the linear
// correlation h = max(0, 1 - ||y_j - x_i - x_k|| / sigma) (KPConv Eq. 2-3). Neighbour lists are padded with
// the support count (a shadow point far away with zero features).
class KpConvImpl : public torch::nn::Module {
 public:
  KpConvImpl(int in_channels, int out_channels, int kernel_points, double kernel_radius_m, double sigma_m);
  // queries [Nq, 3], supports [Ns, 3], neighbors [Nq, M] (long), features [Ns, Cin] -> [Nq, Cout]
  torch::Tensor forward(const torch::Tensor& queries, const torch::Tensor& supports,
                        const torch::Tensor& neighbors, const torch::Tensor& features);

 private:
  torch::Tensor kernel_, weight_;
  double sigma_;
};
TORCH_MODULE(KpConv);

struct PackedLevel {
  torch::Tensor points;   // [N, 3] cloud frame, all samples of the batch concatenated
  torch::Tensor conv_nb;  // [N, M] long into this level (pad = N)
  torch::Tensor pool_nb;  // level > 0: [N, M] long into level l-1 (pad = N_{l-1})
  torch::Tensor parent;   // level < 3: [N] long into level l+1
};

class KpFcnnImpl : public torch::nn::Module {
 public:
  explicit KpFcnnImpl(const ModelConfig& config);
  std::array<torch::Tensor, kLevels> forward(const std::array<PackedLevel, kLevels>& levels);

 private:
  struct Block {
    torch::nn::Linear in{nullptr}, out{nullptr}, shortcut{nullptr};
    KpConv conv{nullptr};
    torch::nn::BatchNorm1d bn_in{nullptr}, bn_conv{nullptr}, bn_out{nullptr};
    bool strided = false;
  };
  torch::Tensor run_block(Block& b, const torch::Tensor& q, const torch::Tensor& s, const torch::Tensor& nb,
                          const torch::Tensor& x);
  torch::nn::Linear input_{nullptr};
  std::array<std::vector<Block>, kLevels> blocks_;
  std::array<torch::nn::Linear, kLevels> heads_{nullptr, nullptr, nullptr, nullptr};
  std::array<torch::nn::LayerNorm, kLevels> norms_{nullptr, nullptr, nullptr, nullptr};
};
TORCH_MODULE(KpFcnn);

}  // namespace i2p::model
