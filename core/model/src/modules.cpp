#include "i2p/model/modules.hpp"

#include <cmath>

namespace i2p::model {

namespace F = torch::nn::functional;
using torch::indexing::Ellipsis;
using torch::indexing::None;
using torch::indexing::Slice;

torch::Tensor positional_encoding(const torch::Tensor& x, int frequencies) {
  if (frequencies == 0) return x;
  auto freqs = torch::pow(2.0, torch::arange(frequencies, x.options())) * M_PI;  // [F]
  auto xf = x.unsqueeze(-1) * freqs;                                             // [..., D, F]
  return torch::cat({x, torch::sin(xf).flatten(-2), torch::cos(xf).flatten(-2)}, -1);
}

torch::Tensor scale_intrinsics(const torch::Tensor& K, double sx, double sy) {
  auto scale = torch::tensor({sx, sy, 1.0}, K.options()).view({1, 3, 1});
  return K * scale;  // row 0 (fx, 0, cx) by sx, row 1 (0, fy, cy) by sy
}

torch::Tensor resize_nearest(const torch::Tensor& map, int64_t h, int64_t w) {
  const int64_t H = map.size(2), W = map.size(3);
  if (H == h && W == w) return map;
  auto opts = torch::TensorOptions().dtype(torch::kLong).device(map.device());
  auto rows = torch::div(torch::arange(h, opts) * H, h, "floor");
  auto cols = torch::div(torch::arange(w, opts) * W, w, "floor");
  return map.index_select(2, rows).index_select(3, cols);
}

Projected project_points(const torch::Tensor& points_cloud, const torch::Tensor& T_cam_cloud,
                         const torch::Tensor& K, double min_depth_m) {
  auto R = T_cam_cloud.index({Slice(), Slice(0, 3), Slice(0, 3)});
  auto t = T_cam_cloud.index({Slice(), Slice(0, 3), 3});
  auto Xc = torch::matmul(points_cloud, R.transpose(1, 2)) + t.unsqueeze(1);  // [B, N, 3]
  auto z = Xc.index({Ellipsis, 2});
  auto zs = z.clamp_min(min_depth_m);
  auto fx = K.index({Slice(), 0, 0}).unsqueeze(1), fy = K.index({Slice(), 1, 1}).unsqueeze(1);
  auto cx = K.index({Slice(), 0, 2}).unsqueeze(1), cy = K.index({Slice(), 1, 2}).unsqueeze(1);
  auto u = fx * Xc.index({Ellipsis, 0}) / zs + cx;
  auto v = fy * Xc.index({Ellipsis, 1}) / zs + cy;
  return {torch::stack({u, v}, -1), z};
}

// ---------------------------------------------------------------------------------------------------------
// RMDE

RmdeImpl::RmdeImpl(const ModelConfig& c, int level)
    : variant_(c.rmde),
      samples_(c.rmde == RmdeVariant::kSurfacePoint ? 1 : c.rmde_samples),
      frequencies_(c.pe_frequencies),
      s_min_(c.rmde_s_min_m[level]),
      s_max_(c.rmde_s_max_m[level]),
      tau_(c.rmde_tau[level]),
      eps_(c.rmde_eps),
      position_scale_(c.position_scale_m),
      depth_scale_(c.depth_scale_m) {
  const int C = c.feature_dim;
  const int pe = 1 + 2 * frequencies_;
  // Offsets rho_k in [-1, 1] (Eq. 4); a single sample sits on the predicted surface.
  rho_ = register_buffer("rho", samples_ == 1 ? torch::zeros({1}) : torch::linspace(-1.0, 1.0, samples_));
  switch (variant_) {
    case RmdeVariant::kNone:
      break;
    case RmdeVariant::kRawDepth:
      eta_ = register_module("eta", torch::nn::Linear(C + 2, C));
      break;
    case RmdeVariant::kDepthRay:
      phi_ = register_module("phi", torch::nn::Sequential(torch::nn::Linear(pe + 3 * pe + 1, C),
                                                          torch::nn::ReLU(), torch::nn::Linear(C, C)));
      break;
    case RmdeVariant::kSurfacePoint:
    case RmdeVariant::kUniformRays:
    case RmdeVariant::kFull:
      // h_ik = [gamma_p(p); gamma_d(d); gamma_z(dz); C-bar] (Eq. 7) -> phi (Eq. 8); gate eta([f; e; C-bar])
      // (Eq. 12).
      phi_ = register_module("phi", torch::nn::Sequential(torch::nn::Linear(3 * pe + 3 * pe + pe + 1, C),
                                                          torch::nn::ReLU(), torch::nn::Linear(C, C)));
      eta_ = register_module("eta", torch::nn::Linear(2 * C + 1, C));
      break;
  }
}

torch::Tensor RmdeImpl::descriptor(const torch::Tensor& p, const torch::Tensor& d, const torch::Tensor& dz,
                                   const torch::Tensor& cbar) const {
  // p [B, HW, N, 3], d [B, HW, 3], dz [B, HW, N], cbar [B, HW] -> h [B, HW, N, Dh] (Eq. 7)
  const int64_t N = p.size(2);
  auto gp = positional_encoding(p / position_scale_, frequencies_);
  auto gd = positional_encoding(d, frequencies_).unsqueeze(2).expand({-1, -1, N, -1});
  auto gz = positional_encoding(dz.unsqueeze(-1), frequencies_);
  auto c = cbar.unsqueeze(-1).unsqueeze(-1).expand({-1, -1, N, 1});
  return torch::cat({gp, gd, gz, c}, -1);
}

RmdeOutput RmdeImpl::forward(const torch::Tensor& features, const torch::Tensor& depth_m,
                             const torch::Tensor& confidence, const torch::Tensor& K_l) {
  RmdeOutput out;
  if (variant_ == RmdeVariant::kNone) {
    out.features = features;
    return out;
  }
  const int64_t B = features.size(0), C = features.size(1), H = features.size(2), W = features.size(3),
                HW = H * W;
  auto opts = features.options();
  auto f = features.flatten(2).transpose(1, 2);  // [B, HW, C]
  auto D = depth_m.reshape({B, HW});
  auto valid = (D > 0).to(opts.dtype());
  auto cbar = confidence.reshape({B, HW}).clamp(0.0, 1.0) * valid;

  // Rays of the feature locations with the level's intrinsics (Eq. 1-2).
  auto cols = torch::arange(W, opts).view({1, 1, W}).expand({B, H, W});
  auto rows = torch::arange(H, opts).view({1, H, 1}).expand({B, H, W});
  auto fx = K_l.index({Slice(), 0, 0}).view({B, 1, 1}), fy = K_l.index({Slice(), 1, 1}).view({B, 1, 1});
  auto cx = K_l.index({Slice(), 0, 2}).view({B, 1, 1}), cy = K_l.index({Slice(), 1, 2}).view({B, 1, 1});
  auto rx = ((cols - cx) / fx).reshape({B, HW}), ry = ((rows - cy) / fy).reshape({B, HW});
  auto d_tilde = torch::stack({rx, ry, torch::ones_like(rx)}, -1);  // [B, HW, 3]
  auto d_unit = d_tilde / d_tilde.norm(2, -1, true);

  if (variant_ == RmdeVariant::kRawDepth) {
    auto x = torch::cat({f, (D / depth_scale_).unsqueeze(-1), valid.unsqueeze(-1)}, -1);
    out.features = (f + eta_->forward(x)).transpose(1, 2).reshape({B, C, H, W});
    return out;
  }
  if (variant_ == RmdeVariant::kDepthRay) {
    auto gz = positional_encoding(torch::log(D + eps_).unsqueeze(-1) / std::log(depth_scale_), frequencies_);
    auto x = torch::cat({gz, positional_encoding(d_unit, frequencies_), valid.unsqueeze(-1)}, -1);
    out.features = (f + valid.unsqueeze(-1) * phi_->forward(x)).transpose(1, 2).reshape({B, C, H, W});
    return out;
  }

  const bool full = variant_ == RmdeVariant::kFull;
  // Sampling radius s_i (Eq. 3); without confidence a fixed mid-range radius.
  auto s =
      full ? s_min_ + (s_max_ - s_min_) * (1.0 - cbar) : torch::full({B, HW}, 0.5 * (s_min_ + s_max_), opts);
  auto z = torch::clamp_min(D.unsqueeze(-1) + rho_.view({1, 1, -1}) * s.unsqueeze(-1), eps_);  // Eq. 4
  auto p = z.unsqueeze(-1) * d_tilde.unsqueeze(2);                                             // Eq. 5
  auto dz = torch::log(z + eps_) - torch::log(D + eps_).unsqueeze(-1);                         // Eq. 6
  // Variants without confidence see C-bar = 1 wherever depth is valid.
  auto c_used = full ? cbar : valid;
  auto e_k = phi_->forward(descriptor(p, d_unit, dz, c_used));  // [B, HW, N, C] (Eq. 8)
  torch::Tensor w;
  if (full) {
    auto w_tilde =
        cbar.unsqueeze(-1) * torch::exp(-dz.abs() / (tau_ + eps_)) + (1.0 - cbar.unsqueeze(-1));  // Eq. 10
    w = w_tilde / w_tilde.sum(-1, true);                                                          // Eq. 11
  } else {
    w = torch::full_like(z, 1.0 / static_cast<double>(z.size(-1)));
  }
  auto e = (w.unsqueeze(-1) * e_k).sum(2);                                               // Eq. 9 [B, HW, C]
  auto g = torch::sigmoid(eta_->forward(torch::cat({f, e, c_used.unsqueeze(-1)}, -1)));  // Eq. 12
  auto f_hat = f + c_used.unsqueeze(-1) * (g * e);                                       // Eq. 13
  out.features = f_hat.transpose(1, 2).reshape({B, C, H, W});                            // Eq. 14
  out.radius = s;
  out.z = z;
  out.dz = dz;
  out.weights = w;
  return out;
}

// ---------------------------------------------------------------------------------------------------------
// PVL

PvlImpl::PvlImpl(int point_dim, int image_dim) {
  psi_ = register_module("psi", torch::nn::Linear(image_dim, point_dim));
  // A small start keeps early training close to the geometry-only point features, while every parameter
  // still receives a gradient.
  w_ = register_parameter("w", torch::full({point_dim}, 0.1));
}

torch::Tensor PvlImpl::forward(const torch::Tensor& point_features, const torch::Tensor& points_cloud,
                               const torch::Tensor& point_mask, const torch::Tensor& image_tokens,
                               int64_t h_l, int64_t w_l, const torch::Tensor& K_l,
                               const torch::Tensor& T_coarse, bool delta) {
  if (!delta) return point_features;  // delta^l = 0
  auto proj = project_points(points_cloud, T_coarse.detach(), K_l);
  auto u = torch::round(proj.uv.index({Ellipsis, 0})),
       v = torch::round(proj.uv.index({Ellipsis, 1}));  // Eq. 15
  auto m = point_mask & (proj.z > 1e-3) & (u >= 0) & (u <= static_cast<double>(w_l - 1)) & (v >= 0) &
           (v <= static_cast<double>(h_l - 1));
  auto idx = (v.clamp(0, static_cast<double>(h_l - 1)) * static_cast<double>(w_l) +
              u.clamp(0, static_cast<double>(w_l - 1)))
                 .to(torch::kLong);
  auto z =
      torch::gather(image_tokens, 1, idx.unsqueeze(-1).expand({-1, -1, image_tokens.size(2)}));  // G(X_I, u)
  auto z_bar = psi_->forward(z);
  auto update = m.unsqueeze(-1).to(point_features.dtype()) * (torch::tanh(w_) * z_bar);  // Eq. 16
  return point_features + update;
}

// ---------------------------------------------------------------------------------------------------------
// CQP support prior

torch::Tensor support_prior(const torch::Tensor& points_cloud, const torch::Tensor& point_mask,
                            const torch::Tensor& T, const torch::Tensor& K_l, int64_t h_l, int64_t w_l,
                            double sigma_cells) {
  torch::NoGradGuard no_grad;
  const int64_t B = points_cloud.size(0), N = points_cloud.size(1);
  auto opts = points_cloud.options();
  auto proj = project_points(points_cloud, T, K_l);
  auto uv = proj.uv;
  auto inside =
      (uv.index({Ellipsis, 0}) >= -0.5) & (uv.index({Ellipsis, 0}) < static_cast<double>(w_l) - 0.5) &
      (uv.index({Ellipsis, 1}) >= -0.5) & (uv.index({Ellipsis, 1}) < static_cast<double>(h_l) - 0.5);
  auto m = (point_mask & (proj.z > 1e-3) & inside).to(opts.dtype());  // m_i
  const int64_t r = static_cast<int64_t>(std::ceil(3.0 * sigma_cells));
  auto range = torch::arange(-r, r + 1, opts);
  auto off = torch::stack(torch::meshgrid({range, range}, "ij"), -1).reshape({-1, 2}).flip(-1);  // (dx, dy)
  auto centre = torch::round(uv).unsqueeze(2);    // [B, N, 1, 2]
  auto cells = centre + off.view({1, 1, -1, 2});  // [B, N, Wn, 2]
  auto cx = cells.index({Ellipsis, 0}), cy = cells.index({Ellipsis, 1});
  auto cell_ok =
      (cx >= 0) & (cx <= static_cast<double>(w_l - 1)) & (cy >= 0) & (cy <= static_cast<double>(h_l - 1));
  auto d2 = (cells - uv.unsqueeze(2)).pow(2).sum(-1);
  auto weight = torch::exp(-d2 / (2.0 * sigma_cells * sigma_cells)) * cell_ok.to(opts.dtype()) *
                m.unsqueeze(-1);  // Eq. 19
  auto b = torch::arange(B, opts.dtype(torch::kLong)).view({B, 1, 1}).expand({B, N, off.size(0)});
  auto flat = b * (h_l * w_l) + (cy.clamp(0, static_cast<double>(h_l - 1)) * static_cast<double>(w_l) +
                                 cx.clamp(0, static_cast<double>(w_l - 1)))
                                    .to(torch::kLong);
  auto S = torch::zeros({B * h_l * w_l}, opts)
               .index_add_(0, flat.reshape({-1}), weight.reshape({-1}))
               .view({B, h_l * w_l});
  return S / std::get<0>(S.max(1, true)).clamp_min(1e-12);
}

// ---------------------------------------------------------------------------------------------------------
// Pose solver

namespace {
torch::Tensor skew(const torch::Tensor& v) {  // [..., 3] -> [..., 3, 3]
  auto x = v.index({Ellipsis, 0}), y = v.index({Ellipsis, 1}), z = v.index({Ellipsis, 2});
  auto o = torch::zeros_like(x);
  return torch::stack(
      {torch::stack({o, -z, y}, -1), torch::stack({z, o, -x}, -1), torch::stack({-y, x, o}, -1)}, -2);
}
}  // namespace

torch::Tensor so3_exp(const torch::Tensor& phi) {
  auto theta2 = phi.pow(2).sum(-1, true).unsqueeze(-1);  // [..., 1, 1]
  auto small = theta2 < 1e-8;
  auto theta = torch::sqrt(torch::where(small, torch::ones_like(theta2), theta2));
  auto A = torch::where(small, 1.0 - theta2 / 6.0, torch::sin(theta) / theta);
  auto Bc = torch::where(small, 0.5 - theta2 / 24.0, (1.0 - torch::cos(theta)) / theta.pow(2));
  auto Kx = skew(phi);
  auto I = torch::eye(3, phi.options()).expand_as(Kx);
  return I + A * Kx + Bc * torch::matmul(Kx, Kx);
}

torch::Tensor weighted_pnp(const torch::Tensor& X_in, const torch::Tensor& u_in, const torch::Tensor& w_in,
                           const torch::Tensor& K_in, const torch::Tensor& T_init, const PnpSettings& st,
                           torch::Tensor* update) {
  const auto dtype = X_in.scalar_type();
  auto X = X_in.to(torch::kDouble), u_obs = u_in.to(torch::kDouble), wq = w_in.to(torch::kDouble);
  auto K = K_in.to(torch::kDouble), T0 = T_init.to(torch::kDouble);
  const int64_t B = X.size(0);
  auto R = T0.index({Slice(), Slice(0, 3), Slice(0, 3)});
  auto t = T0.index({Slice(), Slice(0, 3), 3});
  auto fx = K.index({Slice(), 0, 0}).unsqueeze(1), fy = K.index({Slice(), 1, 1}).unsqueeze(1);
  auto cx = K.index({Slice(), 0, 2}).unsqueeze(1), cy = K.index({Slice(), 1, 2}).unsqueeze(1);
  auto I3 = torch::eye(3, X.options()).view({1, 1, 3, 3});
  auto I6 = torch::eye(6, X.options()).unsqueeze(0);
  // Prior precision on the accumulated update (translation, rotation), [1, 6].
  const double mu_t = st.prior_sigma_m > 0 ? std::pow(st.huber_px / st.prior_sigma_m, 2) : 0.0;
  const double mu_r = st.prior_sigma_rad > 0 ? std::pow(st.huber_px / st.prior_sigma_rad, 2) : 0.0;
  auto mu = torch::tensor({mu_t, mu_t, mu_t, mu_r, mu_r, mu_r}, X.options()).unsqueeze(0);
  auto acc = torch::zeros({B, 6}, X.options());  // sum of the updates so far (first order: log(T T_init^-1))
  const bool prior = mu_t > 0 || mu_r > 0, track = prior || update != nullptr;
  for (int it = 0; it < st.iterations; ++it) {
    auto Xc = torch::matmul(X, R.transpose(1, 2)) + t.unsqueeze(1);  // [B, Q, 3]
    auto z = Xc.index({Ellipsis, 2}).clamp_min(st.min_depth_m);
    auto x = Xc.index({Ellipsis, 0}), y = Xc.index({Ellipsis, 1});
    auto r = torch::stack(
        {fx * x / z + cx - u_obs.index({Ellipsis, 0}), fy * y / z + cy - u_obs.index({Ellipsis, 1})}, -1);
    auto zero = torch::zeros_like(z);
    // d(u, v)/d(X_c) [B, Q, 2, 3]
    auto Jp = torch::stack({torch::stack({fx / z, zero, -fx * x / z.pow(2)}, -1),
                            torch::stack({zero, fy / z, -fy * y / z.pow(2)}, -1)},
                           -2);
    // d(X_c)/d(xi) = [I, -[X_c]x] [B, Q, 3, 6] for Exp(xi) applied on the left.
    auto Jx = torch::cat({I3.expand({B, Xc.size(1), 3, 3}), -skew(Xc)}, -1);
    auto J = torch::matmul(Jp, Jx);  // [B, Q, 2, 6]
    auto rn = r.detach().norm(2, -1);
    auto huber = torch::where(rn <= st.huber_px, torch::ones_like(rn), st.huber_px / rn.clamp_min(1e-12));
    auto W = (wq * huber).unsqueeze(-1).unsqueeze(-1);    // [B, Q, 1, 1]
    auto JtW = J.transpose(-1, -2) * W;                   // [B, Q, 6, 2]
    auto H = torch::matmul(JtW, J).sum(1);                // [B, 6, 6]
    auto g = torch::matmul(JtW, r.unsqueeze(-1)).sum(1);  // [B, 6, 1]
    auto trace = H.diagonal(0, -2, -1).sum(-1).view({B, 1, 1});
    H = H + (st.damping * trace / 6.0 + 1e-9) * I6;
    if (prior) {
      // mu/2 |acc + xi|^2: H += diag(mu), g += mu * acc.
      H = H + torch::diag_embed(mu.expand({B, 6}));
      g = g + (mu * acc).unsqueeze(-1);
    }
    auto xi = -torch::linalg_solve(H, g).squeeze(-1);  // [B, 6]
    if (track) acc = acc + xi;
    left_twist(R, t, xi);
  }
  if (update) *update = acc.to(dtype);
  return se3_matrix(R, t).to(dtype);
}

void left_twist(torch::Tensor& R, torch::Tensor& t, const torch::Tensor& xi) {
  auto dR = so3_exp(xi.index({Slice(), Slice(3, 6)}));
  R = torch::matmul(dR, R);
  t = torch::matmul(dR, t.unsqueeze(-1)).squeeze(-1) + xi.index({Slice(), Slice(0, 3)});
}

torch::Tensor se3_matrix(const torch::Tensor& R, const torch::Tensor& t) {
  auto bottom = torch::tensor({0.0, 0.0, 0.0, 1.0}, R.options()).view({1, 1, 4}).expand({R.size(0), 1, 4});
  return torch::cat({torch::cat({R, t.unsqueeze(-1)}, -1), bottom}, 1);
}

torch::Tensor apply_twist(const torch::Tensor& T, const torch::Tensor& xi) {
  auto R = T.index({Slice(), Slice(0, 3), Slice(0, 3)});
  auto t = T.index({Slice(), Slice(0, 3), 3});
  left_twist(R, t, xi);
  return se3_matrix(R, t);
}

// ---------------------------------------------------------------------------------------------------------
// Losses

torch::Tensor rotation_geodesic(const torch::Tensor& R1, const torch::Tensor& R2) {
  auto n = torch::sqrt((R1 - R2).pow(2).sum({-2, -1}) + 1e-12);
  return 2.0 * torch::asin(torch::clamp(n / (2.0 * std::sqrt(2.0)), 0.0, 1.0 - 1e-7));
}

torch::Tensor pose_loss(const torch::Tensor& T, const torch::Tensor& T_gt, double lambda_R) {
  auto dt = (T.index({Slice(), Slice(0, 3), 3}) - T_gt.index({Slice(), Slice(0, 3), 3})).abs().sum(-1);
  auto dR = rotation_geodesic(T.index({Slice(), Slice(0, 3), Slice(0, 3)}),
                              T_gt.index({Slice(), Slice(0, 3), Slice(0, 3)}));
  return dt + lambda_R * dR;
}

torch::Tensor support_kl(const torch::Tensor& heat, const torch::Tensor& support, double eps) {
  auto total = support.sum(-1, true);  // [B, 1]
  auto s = support / total.clamp_min(1e-12);
  auto kl = (heat * (torch::log(heat + eps) - torch::log(s.unsqueeze(1) + eps))).sum(-1).mean(-1);  // [B]
  return torch::where(total.squeeze(-1) > 0, kl, torch::zeros_like(kl));
}

}  // namespace i2p::model
