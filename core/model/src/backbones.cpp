#include "i2p/model/backbones.hpp"

#include <cmath>
#include <cstdio>

namespace i2p::model {

namespace F = torch::nn::functional;
namespace nn = torch::nn;

namespace {

// ResNet basic block (He et al., CVPR 2016): two 3x3 convolutions with a projection shortcut when the shape
// changes.
class BasicBlockImpl : public nn::Module {
 public:
  BasicBlockImpl(int in, int out, int stride) {
    conv1_ = register_module("conv1",
                             nn::Conv2d(nn::Conv2dOptions(in, out, 3).stride(stride).padding(1).bias(false)));
    bn1_ = register_module("bn1", nn::BatchNorm2d(out));
    conv2_ = register_module("conv2", nn::Conv2d(nn::Conv2dOptions(out, out, 3).padding(1).bias(false)));
    bn2_ = register_module("bn2", nn::BatchNorm2d(out));
    if (stride != 1 || in != out) {
      down_ = register_module(
          "down", nn::Sequential(nn::Conv2d(nn::Conv2dOptions(in, out, 1).stride(stride).bias(false)),
                                 nn::BatchNorm2d(out)));
    }
  }
  torch::Tensor forward(const torch::Tensor& x) {
    auto y = torch::relu(bn1_(conv1_(x)));
    y = bn2_(conv2_(y));
    return torch::relu(y + (down_ ? down_->forward(x) : x));
  }

 private:
  nn::Conv2d conv1_{nullptr}, conv2_{nullptr};
  nn::BatchNorm2d bn1_{nullptr}, bn2_{nullptr};
  nn::Sequential down_{nullptr};
};
TORCH_MODULE(BasicBlock);

// Centre plus (n - 1) points on a Fibonacci sphere of the given radius: a fixed, well-spread rigid kernel.
torch::Tensor kernel_points(int n, double radius) {
  std::vector<float> xyz(3, 0.0f);
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < n - 1; ++i) {
    const double y = 1.0 - 2.0 * (i + 0.5) / (n - 1);
    const double r = std::sqrt(std::max(0.0, 1.0 - y * y));
    const double a = golden * i;
    xyz.push_back(static_cast<float>(radius * r * std::cos(a)));
    xyz.push_back(static_cast<float>(radius * y));
    xyz.push_back(static_cast<float>(radius * r * std::sin(a)));
  }
  return torch::from_blob(xyz.data(), {n, 3}, torch::kFloat).clone();
}

}  // namespace

ResNetFpnImpl::ResNetFpnImpl(const ModelConfig& c) {
  stem_ = register_module(
      "stem",
      nn::Sequential(nn::Conv2d(nn::Conv2dOptions(3, c.stem_channels, 7).stride(2).padding(3).bias(false)),
                     nn::BatchNorm2d(c.stem_channels), nn::ReLU(),
                     nn::MaxPool2d(nn::MaxPool2dOptions(3).stride(2).padding(1))));
  int in = c.stem_channels;
  for (int l = 0; l < kLevels; ++l) {
    nn::Sequential stage;
    for (int b = 0; b < c.resnet_blocks[l]; ++b) {
      stage->push_back(
          BasicBlock(b == 0 ? in : c.resnet_channels[l], c.resnet_channels[l], (b == 0 && l > 0) ? 2 : 1));
    }
    in = c.resnet_channels[l];
    stages_[l] = register_module("stage" + std::to_string(l), stage);
    lateral_[l] =
        register_module("lateral" + std::to_string(l), nn::Conv2d(nn::Conv2dOptions(in, c.feature_dim, 1)));
    smooth_[l] = register_module("smooth" + std::to_string(l),
                                 nn::Conv2d(nn::Conv2dOptions(c.feature_dim, c.feature_dim, 3).padding(1)));
  }
}

std::array<torch::Tensor, kLevels> ResNetFpnImpl::forward(const torch::Tensor& image) {
  std::array<torch::Tensor, kLevels> c, p;
  auto x = stem_->forward(image);
  for (int l = 0; l < kLevels; ++l) c[l] = x = stages_[l]->forward(x);
  // FPN (Lin et al., CVPR 2017): lateral 1x1, top-down nearest upsampling and addition, 3x3 smoothing.
  torch::Tensor top;
  for (int l = kLevels - 1; l >= 0; --l) {
    auto lat = lateral_[l]->forward(c[l]);
    if (top.defined())
      lat = lat + F::interpolate(top, F::InterpolateFuncOptions()
                                          .size(std::vector<int64_t>{lat.size(2), lat.size(3)})
                                          .mode(torch::kNearest));
    top = lat;
    p[l] = smooth_[l]->forward(lat);
  }
  return p;
}

KpConvImpl::KpConvImpl(int in, int out, int k, double kernel_radius_m, double sigma_m) : sigma_(sigma_m) {
  kernel_ = register_buffer("kernel", kernel_points(k, kernel_radius_m));
  weight_ = register_parameter("weight", torch::randn({k, in, out}) * std::sqrt(2.0 / in));
}

torch::Tensor KpConvImpl::forward(const torch::Tensor& queries, const torch::Tensor& supports,
                                  const torch::Tensor& nb, const torch::Tensor& x) {
  const int64_t Nq = queries.size(0), M = nb.size(1), Ns = supports.size(0), C = x.size(1),
                K = kernel_.size(0);
  auto s_pad = torch::cat({supports, torch::full({1, 3}, 1e6, supports.options())}, 0);
  auto x_pad = torch::cat({x, torch::zeros({1, C}, x.options())}, 0);
  auto flat = nb.reshape({-1});
  auto rel = s_pad.index_select(0, flat).view({Nq, M, 3}) - queries.unsqueeze(1);  // y_j - x_i
  auto dist = (rel.unsqueeze(2) - kernel_.view({1, 1, K, 3})).norm(2, -1);         // [Nq, M, K]
  auto h = torch::clamp_min(1.0 - dist / sigma_, 0.0);                             // linear correlation
  auto nx = x_pad.index_select(0, flat).view({Nq, M, C});
  auto wf = torch::matmul(h.transpose(1, 2), nx);  // [Nq, K, C]
  auto out = torch::matmul(wf.reshape({Nq, K * C}), weight_.reshape({K * C, -1}));
  auto count = (nb < Ns).sum(1, true).clamp_min(1).to(out.dtype());
  return out / count;
}

KpFcnnImpl::KpFcnnImpl(const ModelConfig& c) {
  input_ = register_module("input", nn::Linear(2, c.kpconv_channels[0]));
  int in = c.kpconv_channels[0];
  for (int l = 0; l < kLevels; ++l) {
    for (int b = 0; b < c.kpconv_blocks[l]; ++b) {
      Block blk;
      blk.strided = (l > 0 && b == 0);
      const int out = c.kpconv_channels[l];
      const int mid = std::max(1, out / 2);
      // A strided block convolves the finer level's points around this level's points (KPConv's pooling).
      const double grid = c.point_grid_m[blk.strided ? l - 1 : l];
      char name_buf[32];
      std::snprintf(name_buf, sizeof name_buf, "l%db%d", l, b);
      const std::string name = name_buf;
      blk.in = register_module(name + "_in", nn::Linear(in, mid));
      blk.bn_in = register_module(name + "_bn_in", nn::BatchNorm1d(mid));
      blk.conv = register_module(name + "_conv", KpConv(mid, mid, c.kernel_points,
                                                        0.66 * c.conv_radius * grid, c.kernel_extent * grid));
      blk.bn_conv = register_module(name + "_bn_conv", nn::BatchNorm1d(mid));
      blk.out = register_module(name + "_out", nn::Linear(mid, out));
      blk.bn_out = register_module(name + "_bn_out", nn::BatchNorm1d(out));
      if (in != out) blk.shortcut = register_module(name + "_shortcut", nn::Linear(in, out));
      blocks_[l].push_back(blk);
      in = out;
    }
    heads_[l] = register_module("head" + std::to_string(l), nn::Linear(c.kpconv_channels[l], c.feature_dim));
    norms_[l] =
        register_module("norm" + std::to_string(l), nn::LayerNorm(nn::LayerNormOptions({c.feature_dim})));
  }
}

torch::Tensor KpFcnnImpl::run_block(Block& b, const torch::Tensor& q, const torch::Tensor& s,
                                    const torch::Tensor& nb, const torch::Tensor& x) {
  auto y = F::leaky_relu(b.bn_in(b.in(x)), F::LeakyReLUFuncOptions().negative_slope(0.1));
  y = F::leaky_relu(b.bn_conv(b.conv(q, s, nb, y)), F::LeakyReLUFuncOptions().negative_slope(0.1));
  y = b.bn_out(b.out(y));
  torch::Tensor sc = x;
  if (b.strided) {
    // Max pooling of the shortcut over the same neighbourhood (the shadow row is zero).
    auto x_pad = torch::cat({x, torch::zeros({1, x.size(1)}, x.options())}, 0);
    sc =
        std::get<0>(x_pad.index_select(0, nb.reshape({-1})).view({nb.size(0), nb.size(1), x.size(1)}).max(1));
  }
  if (b.shortcut) sc = b.shortcut(sc);
  return F::leaky_relu(y + sc, F::LeakyReLUFuncOptions().negative_slope(0.1));
}

std::array<torch::Tensor, kLevels> KpFcnnImpl::forward(const std::array<PackedLevel, kLevels>& L) {
  // Input features: a constant and the height (y, metres / 5). The protocol's perturbation is a yaw about y
  // and a translation in x and z, so height is the one coordinate it leaves unchanged.
  auto p0 = L[0].points;
  auto x = input_(torch::stack(
      {torch::ones({p0.size(0)}, p0.options()), p0.index({torch::indexing::Slice(), 1}) / 5.0}, 1));
  std::array<torch::Tensor, kLevels> enc;
  for (int l = 0; l < kLevels; ++l) {
    for (auto& b : blocks_[l]) {
      if (b.strided)
        x = run_block(b, L[l].points, L[l - 1].points, L[l].pool_nb, x);
      else
        x = run_block(b, L[l].points, L[l].points, L[l].conv_nb, x);
    }
    enc[l] = x;
  }
  std::array<torch::Tensor, kLevels> out;
  torch::Tensor top;
  for (int l = kLevels - 1; l >= 0; --l) {
    auto y = heads_[l](enc[l]);
    if (top.defined()) y = y + top.index_select(0, L[l].parent);  // nearest-parent upsampling
    out[l] = norms_[l](y);
    top = out[l];
  }
  return out;
}

}  // namespace i2p::model
