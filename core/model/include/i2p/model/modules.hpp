// The building blocks of DPA-I2P (paper Sec. III) as LibTorch modules and functions. Include only in model
// sources and tests: <torch/torch.h> is slow to compile.
//
// Tensor conventions: batch first; poses are [B, 4, 4] homogeneous T_cam_cloud (cloud frame -> camera frame,
// metres); intrinsics K are [B, 3, 3] in pixels of the image (or feature map) they are stated for; pixel
// (col, row) has its centre at (u, v) = (col, row), as in geometry/camera.hpp.
#pragma once

#include <torch/torch.h>

#include "i2p/model/config.hpp"

namespace i2p::model {

// gamma(x) = [x, sin(2^f pi x), cos(2^f pi x)]_{f < F} on the last dimension: [..., D] -> [..., D (1 + 2F)].
torch::Tensor positional_encoding(const torch::Tensor& x, int frequencies);

// Intrinsics scaled to a W_l x H_l map (paper Sec. III-B): f_x W_l / W, f_y H_l / H, c_x W_l / W, c_y H_l /
// H.
torch::Tensor scale_intrinsics(const torch::Tensor& K, double sx, double sy);

// Nearest-neighbour resampling of a [B, 1, H, W] map to h x w, picking pixel floor(i * H / h) (the pixel the
// scaled intrinsics put at feature location i), so no depth is invented across edges.
torch::Tensor resize_nearest(const torch::Tensor& map, int64_t h, int64_t w);

// Projection of cloud-frame points [B, N, 3] under T_cam_cloud with K: uv [B, N, 2] in pixels and z [B, N].
struct Projected {
  torch::Tensor uv, z;
};
// Depths below min_depth_m are clamped to it for the division (z itself is returned unclamped).
Projected project_points(const torch::Tensor& points_cloud, const torch::Tensor& T_cam_cloud,
                         const torch::Tensor& K, double min_depth_m = 1e-6);

// ---------------------------------------------------------------------------------------------------------
// RMDE, Ray-conditioned Metric Depth Encoding (Sec. III-B, Eq. (1)-(14)), for one image level.
struct RmdeOutput {
  torch::Tensor features;  // [B, C, H_l, W_l], the enhanced F-hat_I^l (Eq. 13-14)
  // Diagnostics of the full variant (undefined for the others), per location i = row * W_l + col:
  torch::Tensor radius;   // s_i^l [B, HW], metres (Eq. 3)
  torch::Tensor z;        // z_ik^l [B, HW, N], metres (Eq. 4)
  torch::Tensor dz;       // Delta z_ik^l [B, HW, N] (Eq. 6)
  torch::Tensor weights;  // w_ik^l [B, HW, N] (Eq. 10-11)
};

class RmdeImpl : public torch::nn::Module {
 public:
  RmdeImpl(const ModelConfig& config, int level);
  // features [B, C, H_l, W_l]; depth_m and confidence (C-bar, in [0, 1]) [B, 1, H_l, W_l] at the level's size
  // (depth 0 = no prediction, which must come with confidence 0); K_l [B, 3, 3] scaled to the level.
  RmdeOutput forward(const torch::Tensor& features, const torch::Tensor& depth_m,
                     const torch::Tensor& confidence, const torch::Tensor& K_l);

 private:
  torch::Tensor descriptor(const torch::Tensor& p, const torch::Tensor& d, const torch::Tensor& dz,
                           const torch::Tensor& cbar) const;
  RmdeVariant variant_;
  int samples_, frequencies_;
  double s_min_, s_max_, tau_, eps_, position_scale_, depth_scale_;
  torch::Tensor rho_;                   // [N] offsets in [-1, 1]
  torch::nn::Sequential phi_{nullptr};  // shared encoder phi^l (Eq. 8)
  torch::nn::Linear eta_{nullptr};      // gate projection eta^l (Eq. 12), or the raw-depth projection
};
TORCH_MODULE(Rmde);

// ---------------------------------------------------------------------------------------------------------
// PVL, Projection-consistent Vision Lifting (Sec. III-C, Eq. (15)-(17)).
class PvlImpl : public torch::nn::Module {
 public:
  PvlImpl(int point_dim, int image_dim);
  // point_features [B, N, C_P]; points_cloud [B, N, 3]; point_mask [B, N] (true = a real point, false =
  // padding); image_tokens [B, H_l W_l, C_I] (row-major); K_l scaled to the level; T_coarse [B, 4, 4];
  // delta = the stage indicator delta^l. Points that do not project in front of the camera and inside the
  // level's grid (m_i = 0), padding, and delta = false keep their features exactly.
  torch::Tensor forward(const torch::Tensor& point_features, const torch::Tensor& points_cloud,
                        const torch::Tensor& point_mask, const torch::Tensor& image_tokens, int64_t h_l,
                        int64_t w_l, const torch::Tensor& K_l, const torch::Tensor& T_coarse, bool delta);
  torch::Tensor modulation() const { return w_; }  // w^l [C_P]

 private:
  torch::nn::Linear psi_{nullptr};  // psi^l
  torch::Tensor w_;                 // channel-wise modulation, bounded by tanh (Eq. 16)
};
TORCH_MODULE(Pvl);

// ---------------------------------------------------------------------------------------------------------
// CQP's projective support prior (Sec. III-D, Eq. (19)): S(x) = sum_i m_i exp(-||x - u_i||^2 / (2 sigma^2))
// on the h_l x w_l grid (x = cell centres), with points projected under T (usually T^{l-1}) and K_l.
// Truncated at 3 sigma. Normalised per sample by its maximum, so s lies in [0, 1]; all zeros when no point
// projects. Returned flattened row-major [B, h_l w_l], without gradient (a prior, not a learned quantity).
torch::Tensor support_prior(const torch::Tensor& points_cloud, const torch::Tensor& point_mask,
                            const torch::Tensor& T, const torch::Tensor& K_l, int64_t h_l, int64_t w_l,
                            double sigma_cells);

// ---------------------------------------------------------------------------------------------------------
// Weighted PnP by unrolled Gauss-Newton (Levenberg-damped) on SE(3) from T_init: minimises
// sum_q w_q rho(|| pi(K, T X_q) - u_q ||^2) with a Huber rho, updating T <- Exp(xi) T (left perturbation, xi
// = [translation; rotation]). Differentiable in every input (the unrolled steps are ordinary tensor
// operations). X [B, Q, 3] cloud frame; u [B, Q, 2] pixels; w [B, Q] >= 0; K [B, 3, 3]; T_init [B, 4, 4].
// Computed in float64 and returned in the inputs' dtype.
struct PnpSettings {
  int iterations = 6;
  double damping = 1e-3;
  double min_depth_m = 0.5;
  double huber_px = 8.0;
  // Optional Gaussian prior on the deviation from T_init (0 = off): a residual of huber_px pixels weighs as
  // much as prior_sigma_m metres of translation or prior_sigma_rad radians of rotation (mu = (huber_px /
  // sigma)^2 on the accumulated update). Keeps the start when the correspondences carry little weight.
  double prior_sigma_m = 0.0, prior_sigma_rad = 0.0;
};
// update (optional): the sum of the solver's twists [B, 6] (translation, rotation; left-multiplied, camera
// frame), to first order log(T T_init^-1).
torch::Tensor weighted_pnp(const torch::Tensor& X, const torch::Tensor& u, const torch::Tensor& w,
                           const torch::Tensor& K, const torch::Tensor& T_init, const PnpSettings& settings,
                           torch::Tensor* update = nullptr);
// Exp(xi) T for twists xi [B, 6] (translation, rotation) applied on the left of T [B, 4, 4].
torch::Tensor apply_twist(const torch::Tensor& T, const torch::Tensor& xi);
// The same on rotation R [B, 3, 3] and translation t [B, 3], in place: R <- dR R, t <- dR t + v, dR = Exp(w).
void left_twist(torch::Tensor& R, torch::Tensor& t, const torch::Tensor& xi);
// [R | t; 0 0 0 1] of R [B, 3, 3] and t [B, 3], [B, 4, 4].
torch::Tensor se3_matrix(const torch::Tensor& R, const torch::Tensor& t);

// Rotation matrix of axis-angle vectors [..., 3] (Rodrigues, with a series near 0 so gradients stay finite).
torch::Tensor so3_exp(const torch::Tensor& phi);

// ---------------------------------------------------------------------------------------------------------
// Losses (Sec. III-E).
// Geodesic angle between rotations [B, 3, 3], radians: 2 asin(||R1 - R2||_F / (2 sqrt 2)) (finite gradients).
torch::Tensor rotation_geodesic(const torch::Tensor& R1, const torch::Tensor& R2);
// L_pose = ||t - t_gt||_1 + lambda_R d_R(R, R_gt), per sample [B] (Eq. 22).
torch::Tensor pose_loss(const torch::Tensor& T, const torch::Tensor& T_gt, double lambda_R);
// KL(H_q || s~) averaged over queries, per sample [B] (Eq. 23); s~ = s / sum(s). Samples whose support is all
// zero contribute 0.
torch::Tensor support_kl(const torch::Tensor& heat, const torch::Tensor& support, double eps);

}  // namespace i2p::model
