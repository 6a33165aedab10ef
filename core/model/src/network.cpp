#include "i2p/model/network.hpp"

#include <cmath>
#include <cstring>
#include <limits>

#include "i2p/model/point_ops.hpp"

namespace i2p::model {

namespace nn = torch::nn;
namespace F = torch::nn::functional;
using torch::indexing::Ellipsis;
using torch::indexing::Slice;

namespace {

constexpr double kNegInf = -std::numeric_limits<double>::infinity();

torch::Tensor to_padded(const torch::Tensor& packed, const NetworkInputs& in, int l) {
  auto shape = packed.sizes().vec();
  shape[0] = in.batch * in.max_len[l];
  auto out = torch::zeros(shape, packed.options()).index_add(0, in.pad_index[l], packed);
  shape[0] = in.max_len[l];
  shape.insert(shape.begin(), in.batch);
  return out.view(shape);
}

torch::Tensor padded_mask(const NetworkInputs& in, int l) {
  auto opts = torch::TensorOptions().dtype(torch::kBool).device(in.pad_index[l].device());
  return torch::zeros({in.batch * in.max_len[l]}, opts)
      .index_fill_(0, in.pad_index[l], true)
      .view({in.batch, in.max_len[l]});
}

// Fixed 2D sine encoding of the token grid (DETR style), [h w, dim].
torch::Tensor grid_encoding(int64_t h, int64_t w, int64_t dim, const torch::TensorOptions& opts) {
  const int64_t q = dim / 4;
  auto freq = torch::pow(10000.0, -torch::arange(q, opts) / static_cast<double>(q));  // [q]
  auto ys = (torch::arange(h, opts) + 0.5) / static_cast<double>(h) * 2.0 * M_PI;
  auto xs = (torch::arange(w, opts) + 0.5) / static_cast<double>(w) * 2.0 * M_PI;
  auto gy = ys.view({h, 1, 1}).expand({h, w, 1}) * freq, gx = xs.view({1, w, 1}).expand({h, w, 1}) * freq;
  auto pe =
      torch::cat({torch::sin(gx), torch::cos(gx), torch::sin(gy), torch::cos(gy)}, -1).view({h * w, 4 * q});
  if (4 * q < dim) pe = torch::cat({pe, torch::zeros({h * w, dim - 4 * q}, opts)}, -1);
  return pe;
}

// Q anchor pixels spread over a W x H image by the Halton sequence (bases 2 and 3), [Q, 2].
torch::Tensor anchor_pixels(int64_t Q, int64_t W, int64_t H, const torch::TensorOptions& opts) {
  auto halton = [](int64_t i, int base) {
    double f = 1, r = 0;
    for (int64_t n = i; n > 0; n /= base) {
      f /= base;
      r += f * static_cast<double>(n % base);
    }
    return r;
  };
  auto a = torch::empty({Q, 2}, torch::kDouble);
  for (int64_t q = 0; q < Q; ++q) {
    a[q][0] = halton(q + 1, 2) * static_cast<double>(W);
    a[q][1] = halton(q + 1, 3) * static_cast<double>(H);
  }
  return a.to(opts);
}

torch::Tensor transform_points(const torch::Tensor& pts, const torch::Tensor& T) {
  return torch::matmul(pts, T.index({Slice(), Slice(0, 3), Slice(0, 3)}).transpose(1, 2)) +
         T.index({Slice(), Slice(0, 3), 3}).unsqueeze(1);
}

}  // namespace

NetworkInputs NetworkInputs::to(const torch::Device& device) const {
  NetworkInputs o = *this;
  o.image = image.to(device);
  o.depth_m = depth_m.to(device);
  o.confidence = confidence.to(device);
  o.K = K.to(device);
  for (int l = 0; l < kLevels; ++l) {
    auto mv = [&](const torch::Tensor& t) { return t.defined() ? t.to(device) : t; };
    o.levels[l] = {mv(levels[l].points), mv(levels[l].conv_nb), mv(levels[l].pool_nb), mv(levels[l].parent)};
    o.batch_index[l] = batch_index[l].to(device);
    o.pad_index[l] = pad_index[l].to(device);
  }
  if (T_init.defined()) o.T_init = T_init.to(device);
  return o;
}

namespace {
// A seed from the batch's seed and a sample's key (SampleView::sampling_key): the two combined, then
// splitmix64's finaliser.
std::uint64_t mix_seed(std::uint64_t seed, std::uint64_t key) {
  std::uint64_t z = seed ^ (key + 0x9e3779b97f4a7c15ull + (seed << 6) + (seed >> 2));
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}
}  // namespace

Result<NetworkInputs> make_inputs(std::span<const SampleView> samples, const ModelConfig& c,
                                  std::uint64_t seed) {
  if (samples.empty()) return invalid_argument("batch: no samples");
  const int64_t B = static_cast<int64_t>(samples.size()), H = c.image_height, W = c.image_width;
  NetworkInputs in;
  in.batch = B;
  auto image = torch::empty({B, H, W, 3}, torch::kUInt8);
  in.depth_m = torch::zeros({B, 1, H, W});
  in.confidence = torch::zeros({B, 1, H, W});
  in.K = torch::zeros({B, 3, 3});
  std::vector<PointPyramid> pyramids;
  pyramids.reserve(samples.size());
  for (int64_t b = 0; b < B; ++b) {
    const SampleView& s = samples[static_cast<size_t>(b)];
    const std::string who = "sample " + std::to_string(b) + ": ";
    if (!s.rgb) return invalid_argument(who + "image: missing");
    if (s.camera.width != W || s.camera.height != H)
      return invalid_argument(who + "image: " + std::to_string(s.camera.width) + "x" +
                              std::to_string(s.camera.height) + ", the network expects " + std::to_string(W) +
                              "x" + std::to_string(H));
    if (!s.camera.valid() || !std::isfinite(s.camera.cx) || !std::isfinite(s.camera.cy))
      return invalid_argument(who + "intrinsics: not positive and finite");
    if (!s.xyz || s.num_points == 0) return invalid_argument(who + "cloud: no points");
    if (s.point_stride < 3) return invalid_argument(who + "cloud: point stride below 3");
    if (s.depth_m && !s.confidence) return invalid_argument(who + "depth prior: confidence missing");
    std::memcpy(image[b].data_ptr(), s.rgb, static_cast<size_t>(H * W * 3));
    if (s.depth_m) {
      std::memcpy(in.depth_m[b].data_ptr(), s.depth_m, static_cast<size_t>(H * W) * sizeof(float));
      std::memcpy(in.confidence[b].data_ptr(), s.confidence, static_cast<size_t>(H * W) * sizeof(float));
    }
    auto K_b = in.K[b];
    auto Kb = K_b.accessor<float, 2>();
    Kb[0][0] = static_cast<float>(s.camera.fx);
    Kb[1][1] = static_cast<float>(s.camera.fy);
    Kb[0][2] = static_cast<float>(s.camera.cx);
    Kb[1][2] = static_cast<float>(s.camera.cy);
    Kb[2][2] = 1.0f;
    const std::uint64_t sample_seed =
        s.sampling_key ? mix_seed(seed, *s.sampling_key) : seed + static_cast<std::uint64_t>(b);
    Eigen::Matrix3Xf pts = sample_fixed_count(s.xyz, s.num_points, s.point_stride, c.num_points, sample_seed);
    if (!pts.allFinite()) return invalid_argument(who + "cloud: non-finite coordinates");
    pyramids.push_back(build_pyramid(pts, c, sample_seed));
  }
  // Depth must be finite and non-negative; C-bar in [0, 1]; no confidence without depth.
  if (!torch::isfinite(in.depth_m).all().item<bool>() || (in.depth_m < 0).any().item<bool>())
    return invalid_argument("depth prior: non-finite or negative depth");
  if (!torch::isfinite(in.confidence).all().item<bool>())
    return invalid_argument("depth prior: non-finite confidence");
  in.confidence = in.confidence.clamp(0.0, 1.0) * (in.depth_m > 0).to(torch::kFloat);
  auto mean = torch::tensor({0.485f, 0.456f, 0.406f}).view({1, 3, 1, 1});
  auto stdv = torch::tensor({0.229f, 0.224f, 0.225f}).view({1, 3, 1, 1});
  in.image = (image.permute({0, 3, 1, 2}).to(torch::kFloat) / 255.0f - mean) / stdv;

  // Pack the pyramids: points concatenated, neighbour indices shifted by each sample's offset, the shadow
  // index of every sample mapped to the level's total count.
  std::array<std::vector<int64_t>, kLevels> offsets;
  std::array<int64_t, kLevels> totals{};
  for (int l = 0; l < kLevels; ++l) {
    for (auto& p : pyramids) {
      offsets[l].push_back(totals[l]);
      in.lengths[l].push_back(p.levels[l].count());
      totals[l] += p.levels[l].count();
      in.max_len[l] = std::max<int64_t>(in.max_len[l], p.levels[l].count());
    }
  }
  const int64_t M = c.max_neighbors;
  for (int l = 0; l < kLevels; ++l) {
    auto pts = torch::empty({totals[l], 3});
    auto conv = torch::empty({totals[l], M}, torch::kLong);
    auto pool = l > 0 ? torch::empty({totals[l], M}, torch::kLong) : torch::Tensor();
    auto parent = l < kLevels - 1 ? torch::empty({totals[l]}, torch::kLong) : torch::Tensor();
    auto bidx = torch::empty({totals[l]}, torch::kLong);
    auto pidx = torch::empty({totals[l]}, torch::kLong);
    for (int64_t b = 0; b < B; ++b) {
      const PointLevel& L = pyramids[static_cast<size_t>(b)].levels[l];
      const int64_t n = L.count(), off = offsets[l][static_cast<size_t>(b)];
      std::memcpy(pts[off].data_ptr(), L.points.data(), static_cast<size_t>(n * 3) * sizeof(float));
      auto* cv = conv.data_ptr<int64_t>() + off * M;
      for (int64_t i = 0; i < n * M; ++i) {
        const int j = L.conv_neighbors[static_cast<size_t>(i)];
        cv[i] = j == n ? totals[l] : j + off;
      }
      if (l > 0) {
        const int64_t n_prev = pyramids[static_cast<size_t>(b)].levels[l - 1].count(),
                      off_prev = offsets[l - 1][static_cast<size_t>(b)];
        auto* pv = pool.data_ptr<int64_t>() + off * M;
        for (int64_t i = 0; i < n * M; ++i) {
          const int j = L.pool_neighbors[static_cast<size_t>(i)];
          pv[i] = j == n_prev ? totals[l - 1] : j + off_prev;
        }
      }
      if (l < kLevels - 1) {
        auto* pa = parent.data_ptr<int64_t>() + off;
        for (int64_t i = 0; i < n; ++i)
          pa[i] = L.parent[static_cast<size_t>(i)] + offsets[l + 1][static_cast<size_t>(b)];
      }
      auto* bi = bidx.data_ptr<int64_t>() + off;
      auto* pi = pidx.data_ptr<int64_t>() + off;
      for (int64_t i = 0; i < n; ++i) {
        bi[i] = b;
        pi[i] = b * in.max_len[l] + i;
      }
    }
    in.levels[l] = {pts, conv, pool, parent};
    in.batch_index[l] = bidx;
    in.pad_index[l] = pidx;
  }
  return in;
}

// ---------------------------------------------------------------------------------------------------------

DecoderStageImpl::DecoderStageImpl(int dim, int heads, int ffn_multiplier, double weight_bias)
    : scale_(1.0 / std::sqrt(static_cast<double>(dim))) {
  self1_ = register_module("self1", nn::MultiheadAttention(nn::MultiheadAttentionOptions(dim, heads)));
  cross_image_ =
      register_module("cross_image", nn::MultiheadAttention(nn::MultiheadAttentionOptions(dim, heads)));
  self2_ = register_module("self2", nn::MultiheadAttention(nn::MultiheadAttentionOptions(dim, heads)));
  cross_points_ =
      register_module("cross_points", nn::MultiheadAttention(nn::MultiheadAttentionOptions(dim, heads)));
  for (size_t i = 0; i < norms_.size(); ++i)
    norms_[i] = register_module("norm" + std::to_string(i), nn::LayerNorm(nn::LayerNormOptions({dim})));
  ffn_ = register_module("ffn", nn::Sequential(nn::Linear(dim, dim * ffn_multiplier), nn::ReLU(),
                                               nn::Linear(dim * ffn_multiplier, dim)));
  weight_head_ =
      register_module("weight_head", nn::Sequential(nn::Linear(dim, dim), nn::ReLU(), nn::Linear(dim, 1)));
  if (weight_bias != 0.0) {
    torch::NoGradGuard no_grad;
    weight_head_[2]->as<nn::Linear>()->bias.fill_(weight_bias);
  }
  to_image_ = register_module("to_image", nn::Linear(dim, dim));
  to_points_ = register_module("to_points", nn::Linear(dim, dim));
}

DecoderStageOutput DecoderStageImpl::forward(const torch::Tensor& queries, const torch::Tensor& image_tokens,
                                             const torch::Tensor& point_tokens,
                                             const torch::Tensor& point_mask, const torch::Tensor& points,
                                             const torch::Tensor& grid, const torch::Tensor& support,
                                             double beta, double eps, const torch::Tensor& prune,
                                             const torch::Tensor& anchor_image,
                                             const torch::Tensor& anchor_points) {
  // nn::MultiheadAttention takes (sequence, batch, dim).
  auto seq = [](const torch::Tensor& x) { return x.transpose(0, 1); };
  auto attend = [&](nn::MultiheadAttention& m, const torch::Tensor& q, const torch::Tensor& kv,
                    const torch::Tensor& pad) {
    return std::get<0>(m->forward(seq(q), seq(kv), seq(kv), pad, /*need_weights=*/false)).transpose(0, 1);
  };
  auto q = queries;
  auto n0 = norms_[0](q);
  q = q + attend(self1_, n0, n0, {});
  q = q + attend(cross_image_, norms_[1](q), image_tokens, prune);
  auto n2 = norms_[2](q);
  q = q + attend(self2_, n2, n2, {});
  q = q + attend(cross_points_, norms_[3](q), point_tokens, point_mask.logical_not());
  q = q + ffn_->forward(norms_[4](q));

  DecoderStageOutput out;
  out.queries = q;
  // Image side: B_I = Q X^T / sqrt(C) + beta log(s + eps) (Eq. 20), pruned cells excluded, H_I = softmax,
  // K_I = H_I E_I (Eq. 21).
  auto logits_i = torch::matmul(to_image_(q), image_tokens.transpose(1, 2)) * scale_;
  if (support.defined() && beta > 0) logits_i = logits_i + beta * torch::log(support + eps).unsqueeze(1);
  if (anchor_image.defined()) logits_i = logits_i + anchor_image;
  if (prune.defined()) logits_i = logits_i.masked_fill(prune.unsqueeze(1), kNegInf);
  out.heat = torch::softmax(logits_i, -1);
  out.kp2d = torch::matmul(out.heat, grid.unsqueeze(0).expand({q.size(0), -1, -1}));
  // Point side: softmax-weighted points.
  auto logits_p = torch::matmul(to_points_(q), point_tokens.transpose(1, 2)) * scale_;
  if (anchor_points.defined()) logits_p = logits_p + anchor_points;
  logits_p = logits_p.masked_fill(point_mask.logical_not().unsqueeze(1), kNegInf);
  out.kp3d = torch::matmul(torch::softmax(logits_p, -1), points);
  out.weights = torch::sigmoid(weight_head_->forward(q)).squeeze(-1);
  return out;
}

// ---------------------------------------------------------------------------------------------------------

DpaNetImpl::DpaNetImpl(const ModelConfig& c) : config_(c) {
  if (auto st = c.validate(); !st) throw std::invalid_argument(st.error().message);
  const int C = c.feature_dim;
  image_ = register_module("image", ResNetFpn(c));
  points_ = register_module("points", KpFcnn(c));
  for (int l = 0; l < kLevels; ++l) rmde_[l] = register_module("rmde" + std::to_string(l), Rmde(c, l));
  global_ = register_module("global_image", nn::Linear(C, C));
  // Per point: in-frustum logit, camera-centre offset (dx, dz) and heading vote (h_x, h_z).
  coarse_head_ = register_module("coarse", nn::Sequential(nn::Linear(2 * C, C), nn::ReLU(), nn::Linear(C, C),
                                                          nn::ReLU(), nn::Linear(C, 5)));
  // Cross-modal fusion before the coarse head: the coarse level's points attend to the coarsest image tokens.
  coarse_attention_ = register_module("coarse_attention",
                                      nn::MultiheadAttention(nn::MultiheadAttentionOptions(C, c.num_heads)));
  coarse_norm1_ = register_module("coarse_norm1", nn::LayerNorm(nn::LayerNormOptions({C})));
  coarse_norm2_ = register_module("coarse_norm2", nn::LayerNorm(nn::LayerNormOptions({C})));
  coarse_ffn_ =
      register_module("coarse_ffn", nn::Sequential(nn::Linear(C, 2 * C), nn::ReLU(), nn::Linear(2 * C, C)));
  point_pe_ = register_module("point_pe", nn::Sequential(nn::Linear(3 * (1 + 2 * c.pe_frequencies), C),
                                                         nn::ReLU(), nn::Linear(C, C)));
  for (int s = 0; s < c.num_stages; ++s) {
    // PVL modules exist only where delta^l = 1, so every registered parameter is used.
    pvl_.push_back(c.pvl && c.pvl_stages[s] ? register_module("pvl" + std::to_string(s), Pvl(C, C))
                                            : Pvl(nullptr));
    stages_.push_back(
        register_module("stage" + std::to_string(s), DecoderStage(C, c.num_heads, c.ffn_multiplier,
                                                                  // A good external start: the PnP weights
                                                                  // start at sigmoid(-5) = 0.007, so the
                                                                  // solver's prior (gn_prior_*, when set)
                                                                  // holds the start until correspondences
                                                                  // earn weight.
                                                                  c.external_coarse ? -5.0 : 0.0)));
  }
  queries_ = register_parameter("queries", torch::randn({c.num_queries, C}) * 0.1);
  // External start (our hybrid): each stage's update is gated, T^l = Exp(sigmoid(a_l) xi^l) T^(l-1) with xi^l
  // the solver's update, so untrained correspondences cannot throw a good start away: a_l starts at -3 (gate
  // 0.05) without query anchors, at 0 (gate 0.5) with them (their untrained correspondences already agree
  // with the start); the pose loss opens or closes the gate.
  if (c.external_coarse)
    gates_ = register_parameter("gates", torch::full({c.num_stages}, c.anchor_sigma_px > 0 ? 0.0 : -3.0));
}

int64_t DpaNetImpl::parameter_count() const {
  int64_t n = 0;
  for (const auto& p : parameters()) n += p.numel();
  return n;
}

torch::Tensor coarse_pose(const torch::Tensor& centre_xz, const torch::Tensor& heading_xz) {
  auto h = heading_xz / (heading_xz.norm(2, -1, true) + 1e-6);
  auto s = h.index({Slice(), 0}), c = h.index({Slice(), 1});
  auto o = torch::zeros_like(s), one = torch::ones_like(s);
  // R_cloud_cam = R_y(psi); R_cam_cloud is its transpose.
  auto R_cc = torch::stack(
      {torch::stack({c, o, -s}, -1), torch::stack({o, one, o}, -1), torch::stack({s, o, c}, -1)}, -2);
  auto centre = torch::stack({centre_xz.index({Slice(), 0}), o, centre_xz.index({Slice(), 1})}, -1);
  return se3_matrix(R_cc, -torch::matmul(R_cc, centre.unsqueeze(-1)).squeeze(-1));
}

void DpaNetImpl::forward_coarse(const NetworkInputs& in, const std::array<torch::Tensor, kLevels>& feats,
                                std::array<torch::Tensor, kLevels>& pfeats, NetworkOutputs& out) {
  const ModelConfig& c = config_;
  const int lc = c.coarse_level;
  auto g = global_(feats[kLevels - 1].mean({2, 3}));
  {
    // Each point of the coarse level looks at the image (coarsest tokens with their grid encoding): without
    // it the points could only learn the in-frustum base rate from a single global vector.
    const int64_t h3 = feats[kLevels - 1].size(2), w3 = feats[kLevels - 1].size(3);
    auto X3 = feats[kLevels - 1].flatten(2).transpose(1, 2) +
              grid_encoding(h3, w3, c.feature_dim, feats[kLevels - 1].options()).unsqueeze(0);
    auto P = to_padded(pfeats[lc], in, lc);
    auto q = coarse_norm1_(P).transpose(0, 1), kv = X3.transpose(0, 1);
    P = P + std::get<0>(coarse_attention_->forward(q, kv, kv, {}, /*need_weights=*/false)).transpose(0, 1);
    P = P + coarse_ffn_->forward(coarse_norm2_(P));
    pfeats[lc] = P.reshape({-1, P.size(2)}).index_select(0, in.pad_index[lc]);
  }
  auto h = coarse_head_->forward(torch::cat({pfeats[lc], g.index_select(0, in.batch_index[lc])}, 1));
  out.frustum_logits = h.index({Slice(), 0});
  // Vote weights: the in-frustum probabilities, normalised over the sample's points. They are trained by the
  // in-frustum loss alone (detached here), so the pose loss shapes the votes, not which points vote.
  auto prob = to_padded(torch::sigmoid(out.frustum_logits.detach()), in, lc);  // padding -> 0
  auto alpha = prob / prob.sum(1, true).clamp_min(1e-6);
  auto xz = in.levels[lc].points.index(
      {Slice(), torch::tensor({0, 2}, torch::TensorOptions().dtype(torch::kLong).device(h.device()))});
  auto votes = to_padded(xz + c.coarse_offset_scale_m * h.index({Slice(), Slice(1, 3)}), in, lc);
  auto heading = to_padded(h.index({Slice(), Slice(3, 5)}), in, lc);
  out.T_coarse = coarse_pose((alpha.unsqueeze(-1) * votes).sum(1), (alpha.unsqueeze(-1) * heading).sum(1));
}

NetworkOutputs DpaNetImpl::forward(const NetworkInputs& in, bool coarse_only) {
  const ModelConfig& c = config_;
  const int64_t B = in.batch, H = c.image_height, W = c.image_width;
  auto feats = image_->forward(in.image);
  std::array<torch::Tensor, kLevels> K_l;
  for (int l = 0; l < kLevels; ++l) {
    const int64_t h = feats[l].size(2), w = feats[l].size(3);
    K_l[l] = scale_intrinsics(in.K, static_cast<double>(w) / static_cast<double>(W),
                              static_cast<double>(h) / static_cast<double>(H));
    feats[l] =
        rmde_[l]
            ->forward(feats[l], resize_nearest(in.depth_m, h, w), resize_nearest(in.confidence, h, w), K_l[l])
            .features;
  }
  auto pfeats = points_->forward(in.levels);

  // Coarse pose branch (ICL): each point of the coarse level, with the global image descriptor, gives an
  // in-frustum logit, a vote for the camera centre (its position + an offset) and a heading; the votes are
  // averaged with the points' in-frustum probabilities.
  NetworkOutputs out;
  if (c.external_coarse) {
    if (!in.T_init.defined() || in.T_init.dim() != 3 || in.T_init.size(0) != B || in.T_init.size(1) != 4 ||
        in.T_init.size(2) != 4)
      throw std::invalid_argument("network: external_coarse needs inputs.T_init of shape [batch, 4, 4]");
    out.T_coarse = in.T_init.to(feats[0].options());
  } else {
    forward_coarse(in, feats, pfeats, out);
  }
  if (coarse_only) return out;

  const PnpSettings pnp{c.gn_iterations, c.gn_damping, c.gn_min_depth_m,
                        c.gn_huber_px,   c.gn_prior_m, c.gn_prior_deg * M_PI / 180.0};
  auto q = queries_.unsqueeze(0).expand({B, -1, -1});
  auto T_prev = out.T_coarse;
  auto T_f = out.T_coarse.detach();
  // Query anchor pixels (below), the same for every stage.
  const torch::Tensor anchors = c.external_coarse && c.anchor_sigma_px > 0
                                    ? anchor_pixels(c.num_queries, W, H, feats[0].options())
                                    : torch::Tensor();
  for (int s = 0; s < c.num_stages; ++s) {
    const int l = c.stage_level[s];
    const int64_t h_l = feats[l].size(2), w_l = feats[l].size(3);
    auto opts = feats[l].options();
    auto X_I =
        feats[l].flatten(2).transpose(1, 2) + grid_encoding(h_l, w_l, c.feature_dim, opts).unsqueeze(0);
    auto mask = padded_mask(in, l);
    auto pts = to_padded(in.levels[l].points, in, l);
    auto P = to_padded(pfeats[l], in, l);
    if (!pvl_[s].is_empty()) P = pvl_[s]->forward(P, pts, mask, X_I, h_l, w_l, K_l[l], T_f, /*delta=*/true);
    // Point tokens also see their position in the coarse camera frame (our addition; no gradient to T_f).
    P = P + point_pe_->forward(
                positional_encoding(transform_points(pts, T_f) / c.position_scale_m, c.pe_frequencies));

    const bool bias = c.cqp && c.cqp_stages[s];
    const bool prune_here =
        c.cqp && (c.prune == PruneSchedule::kAll || (c.prune == PruneSchedule::kEarly && c.cqp_stages[s]));
    StageOutput so;
    so.level = l;
    torch::Tensor prune;
    if (bias || prune_here) {
      so.support = support_prior(pts, mask, T_prev.detach(), K_l[l], h_l, w_l, c.support_sigma_cells[s]);
      so.support_loss = bias;
      if (prune_here) {
        // M_sup = [s < tau]; a sample with no support at all is not pruned (it would have no tokens left).
        auto has = (so.support.sum(1, true) > 0);
        prune = (so.support < c.prune_tau[s]) & has;
      }
    }
    // Pixel coordinates (input size) of the token grid: feature location (col, row) is pixel (col W / w_l,
    // row H / h_l), the convention of the scaled intrinsics.
    auto cols = torch::arange(w_l, opts) * (static_cast<double>(W) / static_cast<double>(w_l));
    auto rows = torch::arange(h_l, opts) * (static_cast<double>(H) / static_cast<double>(h_l));
    auto grid =
        torch::stack({cols.view({1, w_l}).expand({h_l, w_l}), rows.view({h_l, 1}).expand({h_l, w_l})}, -1)
            .view({h_l * w_l, 2});
    // Query anchors (external_coarse with anchor_sigma_px > 0; our addition): query q prefers image cells
    // near its anchor pixel a_q and points that project near a_q under this stage's start pose, a Gaussian
    // logit bias -|x - a_q|^2 / (2 sigma^2). Untrained, each query then pairs a pixel with the point seen
    // there, so the correspondences are spread over the image and agree with the start; training moves them
    // to the truth.
    torch::Tensor anchor_image, anchor_points;
    if (anchors.defined()) {
      const auto& a = anchors;  // [Q, 2]
      const double inv = 1.0 / (2.0 * c.anchor_sigma_px * c.anchor_sigma_px);
      anchor_image =
          (-(grid.unsqueeze(0) - a.unsqueeze(1)).square().sum(-1) * inv).unsqueeze(0).expand({B, -1, -1});
      auto proj = project_points(pts, T_prev.detach(), in.K);
      auto d2 = (proj.uv.unsqueeze(1) - a.view({1, -1, 1, 2})).square().sum(-1);  // [B, Q, Np]
      anchor_points =
          (-(d2 * inv).clamp_max(1e4)).masked_fill((proj.z <= c.gn_min_depth_m).unsqueeze(1), -1e4);
    }
    auto d = stages_[s]->forward(q, X_I, P, mask, pts, grid, so.support, bias ? c.support_beta[s] : 0.0,
                                 c.support_eps, prune, anchor_image, anchor_points);
    q = d.queries;
    so.heat = d.heat;
    so.kp2d = d.kp2d;
    so.kp3d = d.kp3d;
    so.weights = d.weights;
    if (gates_.defined()) {
      torch::Tensor xi;
      weighted_pnp(d.kp3d, d.kp2d, d.weights, in.K, T_prev.detach(), pnp, &xi);
      so.T = apply_twist(T_prev.detach(), torch::sigmoid(gates_[s]) * xi);
    } else {
      so.T = weighted_pnp(d.kp3d, d.kp2d, d.weights, in.K, T_prev.detach(), pnp);
    }
    T_prev = so.T;
    out.stages.push_back(std::move(so));
  }
  return out;
}

LossTerms compute_loss(const NetworkOutputs& o, const NetworkInputs& in, const torch::Tensor& T_gt_in,
                       const ModelConfig& c) {
  LossTerms t;
  auto T_gt = T_gt_in.to(o.T_coarse.device(), o.T_coarse.scalar_type());
  auto coarse = pose_loss(o.T_coarse, T_gt, c.lambda_R).mean();
  auto total = c.lambda_c * coarse;
  t.coarse = coarse.item<double>();
  for (size_t s = 0; s < o.stages.size(); ++s) {
    auto ls = pose_loss(o.stages[s].T, T_gt, c.lambda_R).mean();
    total = total + c.lambda_p * c.stage_weights[s] * ls;
    t.refine += c.stage_weights[s] * ls.item<double>();
    if (o.stages[s].support_loss && o.stages[s].support.defined()) {
      auto kl = support_kl(o.stages[s].heat, o.stages[s].support, c.support_eps).mean();
      total = total + c.lambda_s * kl;
      t.support += kl.item<double>();
    }
  }
  // Reprojection of each stage's correspondences under T_gt (our addition): log(1 + |pi(T_gt X_q) - u_q| /
  // s), depths clamped to gn_min_depth_m, averaged over queries and stages.
  if (c.lambda_reproj > 0 && !o.stages.empty()) {
    auto K = in.K.to(T_gt.device(), T_gt.scalar_type());
    torch::Tensor sum;
    for (const auto& st : o.stages) {
      auto uv = project_points(st.kp3d, T_gt, K, c.gn_min_depth_m).uv;
      auto r = torch::sqrt((uv - st.kp2d).square().sum(-1) + 1e-6);
      auto term = torch::log1p(r / c.reproj_scale_px).mean();
      sum = sum.defined() ? sum + term : term;
    }
    sum = sum / static_cast<double>(o.stages.size());
    total = total + c.lambda_reproj * sum;
    t.reproj = sum.item<double>();
  }
  // In-frustum labels of the coarse level's points: in front of the camera and inside the image under T_gt.
  const int lc = c.coarse_level;
  if (o.frustum_logits.defined()) {
    auto pts = to_padded(in.levels[lc].points, in, lc);
    auto proj = project_points(pts, T_gt, in.K.to(T_gt.device()));
    auto u = proj.uv.index({Ellipsis, 0}), v = proj.uv.index({Ellipsis, 1});
    auto inside =
        (proj.z > 0.1) & (u >= -0.5) & (u < c.image_width - 0.5) & (v >= -0.5) & (v < c.image_height - 0.5);
    auto labels = inside.to(o.frustum_logits.dtype()).view({-1}).index_select(0, in.pad_index[lc]);
    auto bce = F::binary_cross_entropy_with_logits(o.frustum_logits, labels);
    total = total + c.lambda_frustum * bce;
    t.frustum = bce.item<double>();
  }
  t.total = total;
  return t;
}

geometry::Pose perturb_start(const geometry::Pose& T_cam_cloud, const ModelConfig& c, std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  const double deg = M_PI / 180.0;
  const geometry::Pose T_cloud_cam = T_cam_cloud.inverse();
  const Eigen::Vector3d dc(c.init_noise_ground_m * n(rng), c.init_noise_height_m * n(rng),
                           c.init_noise_ground_m * n(rng));
  const double yaw = c.init_noise_yaw_deg * deg * n(rng), pitch = c.init_noise_tilt_deg * deg * n(rng),
               roll = c.init_noise_tilt_deg * deg * n(rng);
  // R' = R_y(yaw) R R_x(pitch) R_z(roll): yaw on the cloud's vertical, tilt on the camera's own axes.
  const Eigen::Matrix3d R = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()).toRotationMatrix() *
                            T_cloud_cam.rotation() *
                            Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitX()).toRotationMatrix() *
                            Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return geometry::Pose(R, T_cloud_cam.translation_m() + dc).inverse();
}

geometry::Pose pose_from_tensor(const torch::Tensor& T4x4) {
  auto T = T4x4.detach().to(torch::kCPU, torch::kDouble).contiguous();
  Eigen::Matrix4d M;
  auto a = T.accessor<double, 2>();
  for (int r = 0; r < 4; ++r)
    for (int col = 0; col < 4; ++col) M(r, col) = a[r][col];
  return geometry::Pose::from_matrix(M);
}

torch::Tensor poses_to_tensor(std::span<const geometry::Pose> poses) {
  auto T = torch::empty({static_cast<int64_t>(poses.size()), 4, 4});
  for (size_t b = 0; b < poses.size(); ++b) {
    const Eigen::Matrix4d M = poses[b].matrix();
    for (int r = 0; r < 4; ++r)
      for (int col = 0; col < 4; ++col) T[static_cast<int64_t>(b)][r][col] = static_cast<float>(M(r, col));
  }
  return T;
}

Status save_checkpoint(DpaNet& net, const std::string& path, const CheckpointInfo& info) {
  try {
    torch::serialize::OutputArchive archive;
    net->save(archive);
    archive.write("i2p.config", c10::IValue(net->config().to_text()));
    archive.write("i2p.epoch", c10::IValue(info.epoch));
    archive.write("i2p.data", c10::IValue(info.data));
    archive.save_to(path);
  } catch (const c10::Error& e) {
    return io_error("checkpoint " + path + ": " + e.what_without_backtrace());
  }
  return {};
}

Result<DpaNet> load_checkpoint(const std::string& path, const torch::Device& device, CheckpointInfo* info) {
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(path, torch::kCPU);
    c10::IValue v;
    if (!archive.try_read("i2p.config", v) || !v.isString())
      return invalid_argument("checkpoint " + path + ": no i2p.config record (not an i2p-train checkpoint)");
    auto config = ModelConfig::parse(v.toStringRef());
    if (!config) return invalid_argument("checkpoint " + path + ": " + config.error().message);
    DpaNet net(*config);
    net->load(archive);
    if (info) {
      if (archive.try_read("i2p.epoch", v) && v.isInt()) info->epoch = v.toInt();
      if (archive.try_read("i2p.data", v) && v.isString()) info->data = v.toStringRef();
    }
    net->to(device);
    return net;
  } catch (const c10::Error& e) {
    return io_error("checkpoint " + path + ": " + e.what_without_backtrace());
  } catch (const std::exception& e) {
    return io_error("checkpoint " + path + ": " + e.what());
  }
}

}  // namespace i2p::model
