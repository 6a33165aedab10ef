// Settings of the DPA-I2P network (paper Sec. III and IV-A) in one struct, with the paper's hyperparameters
// as defaults (ModelConfig::paper()) and a `small` preset that trains on 2 CPU cores. No LibTorch here, so
// engines and programs can read and print a configuration without including the network.
//
// Levels: index 0 is the finest. Image level l is the FPN output at stride 4 * 2^l of the 160x512 input
// (40x128, 20x64, 10x32, 5x16); point level l is the KPFCNN stage on a grid of point_grid_m[l].
// Decoder stages: stage s (0-based, s = 0 is the paper's l = 1) attends image and point tokens of level
// stage_level[s] (coarse to fine). PVL and CQP switch per decoder stage (paper: the first two stages).
#pragma once

#include <array>
#include <string>

#include "i2p/common/result.hpp"

namespace i2p::model {

inline constexpr int kLevels = 4;
inline constexpr int kMaxStages = 4;

// The RMDE variants of the paper's Table III.
enum class RmdeVariant {
  kNone,          // "No depth prior": image features unchanged
  kRawDepth,      // "Raw depth concatenation": f + eta([f; D / depth_scale; valid])
  kDepthRay,      // "Depth + ray direction": f + phi([gamma_z(log D); gamma_d(d); valid])
  kSurfacePoint,  // "Surface-point encoding": one sample p = D d~ (rho = 0), gated residual without C-bar
  kUniformRays,   // "Uniform ray sampling w/o confidence": N samples at a fixed radius, uniform weights, no
                  // C-bar
  kFull,          // the full RMDE, Eq. (3)-(12)
};
// The pruning schedules of the paper's Table IV.
enum class PruneSchedule {
  kNone,   // no query pruning
  kEarly,  // the CQP stages only (paper default: first two refinement stages)
  kAll,    // every refinement stage
};

const char* to_string(RmdeVariant v);
const char* to_string(PruneSchedule p);
Result<RmdeVariant> parse_rmde_variant(
    const std::string& s);  // none|raw-depth|depth-ray|surface-point|uniform-rays|full
Result<PruneSchedule> parse_prune_schedule(const std::string& s);  // none|early|all

struct ModelConfig {
  // ---- Input (the protocol's sizes) ----
  int image_height = 160, image_width = 512;  // px, the protocol crop
  int num_points = 40960;  // the network samples (or repeats) the cloud to this many points
  int feature_dim = 128;   // C of every image and point level (paper: 128)

  // ---- Image backbone: ResNet (basic blocks) + FPN ----
  int stem_channels = 64;
  std::array<int, kLevels> resnet_channels{64, 128, 256, 512};
  std::array<int, kLevels> resnet_blocks{3, 4, 6, 3};  // ResNet-34

  // ---- Point backbone: KPFCNN with rigid kernels ----
  std::array<double, kLevels> point_grid_m{0.3, 0.6, 1.2, 2.4};  // grid subsampling cell per level, metres
  std::array<int, kLevels> kpconv_channels{64, 128, 256, 512};
  std::array<int, kLevels> kpconv_blocks{2, 2, 2, 2};
  int kernel_points = 15;         // rigid kernel: centre + 14 points on a sphere
  double conv_radius = 2.5;       // neighbourhood radius, in grid cells of the level (KPConv's default)
  double kernel_extent = 1.2;     // influence distance sigma of a kernel point, in grid cells
  int max_neighbors = 32;         // neighbours kept per point (nearest first)
  int max_level0_points = 20480;  // cap on level-0 points after subsampling (random subset, deterministic)

  // ---- Coarse pose branch (ICL): per-point in-frustum logit, camera centre on the ground plane, heading
  // ----
  int coarse_level = 2;                 // point level whose points vote
  double coarse_offset_scale_m = 20.0;  // the branch's offset outputs are multiplied by this
  // Where T_f comes from. false: the coarse branch above (the paper). true: the caller supplies it
  // (NetworkInputs::T_init, e.g. the `geometric` engine's pose) and the network learns only the refinement
  // stages; the coarse branch is then not run. Our hybrid, not the paper's system.
  bool external_coarse = false;
  // Training with external_coarse: T_init = T_gt with the camera moved and turned about its own centre by
  // zero-mean Gaussian noise of these standard deviations (cloud frame: x, z the ground plane, y down).
  double init_noise_ground_m = 1.0;  // per ground-plane axis
  double init_noise_height_m = 0.1;  // along y
  double init_noise_yaw_deg = 3.0;   // about y
  double init_noise_tilt_deg = 0.5;  // about the camera's x and z axes (pitch, roll)
  // With external_coarse: each query's Gaussian anchor around a fixed pixel (network.cpp), sigma in pixels at
  // the input size; 0 = no anchors.
  double anchor_sigma_px = 40.0;

  // ---- RMDE (Sec. III-B), at every image level ----
  RmdeVariant rmde = RmdeVariant::kFull;
  int rmde_samples = 8;                                           // N; offsets rho_k = linspace(-1, 1, N)
  std::array<double, kLevels> rmde_s_min_m{0.5, 1.0, 2.0, 4.0};   // s_min^l
  std::array<double, kLevels> rmde_s_max_m{2.0, 4.0, 8.0, 16.0};  // s_max^l
  std::array<double, kLevels> rmde_tau{0.02, 0.04, 0.08, 0.16};   // tau_l of Eq. (10), in log-depth units
  double rmde_eps = 1e-3;                                         // epsilon of Eq. (4), (6), (10), metres
  int pe_frequencies = 6;          // gamma(x) = [x, sin(2^f pi x), cos(2^f pi x)], f < pe_frequencies
  double position_scale_m = 80.0;  // points are divided by this before gamma_p
  double depth_scale_m = 80.0;     // raw-depth variant's normalisation

  // ---- Query decoder ----
  int num_queries = 128;  // N_q
  int num_stages = 3;     // L
  int num_heads = 4;
  std::array<int, kMaxStages> stage_level{2, 1, 0, 0};  // image / point level of decoder stage s
  int ffn_multiplier = 2;

  // ---- PVL (Sec. III-C): delta^l per decoder stage ----
  bool pvl = true;
  std::array<bool, kMaxStages> pvl_stages{true, true, false, false};

  // ---- CQP (Sec. III-D) ----
  bool cqp = true;  // support-prior bias beta_l log(s + eps)
  std::array<bool, kMaxStages> cqp_stages{true, true, false, false};  // "early" stages
  PruneSchedule prune = PruneSchedule::kEarly;
  std::array<double, kMaxStages> support_sigma_cells{1.5, 1.5, 1.5, 1.5};  // sigma_l, feature cells
  std::array<double, kMaxStages> support_beta{1.0, 0.5, 0.25, 0.25};       // beta_l
  std::array<double, kMaxStages> prune_tau{0.01, 0.01, 0.01, 0.01};        // tau_l of M_sup, on s in [0, 1]
  double support_eps = 1e-4;

  // ---- Pose solver: weighted PnP by unrolled Gauss-Newton on SE(3) ----
  int gn_iterations = 6;
  double gn_damping = 1e-3;     // Levenberg damping added to the normal equations (relative to their trace)
  double gn_min_depth_m = 0.5;  // depths are clamped to this inside the solver
  double gn_huber_px = 8.0;     // robust weight on reprojection residuals, pixels at the input size
  // Prior on the deviation from the stage's start pose (modules.hpp PnpSettings; 0 = off, the paper's
  // solver): a gn_huber_px residual weighs as much as this many metres / degrees.
  double gn_prior_m = 0.0, gn_prior_deg = 0.0;

  // ---- Losses (Sec. III-E) ----
  double lambda_R = 5.0;        // metres per radian of geodesic rotation error
  double lambda_c = 1.0;        // coarse pose
  double lambda_p = 1.0;        // refined stages
  double lambda_s = 0.1;        // support KL
  double lambda_frustum = 1.0;  // the coarse branch's in-frustum BCE
  // Our addition (0 = off, the paper): every stage's correspondences under T_gt, log(1 + r / reproj_scale_px)
  // with r the distance (px) between kp2d and the projection of kp3d. A direct signal for each query where
  // the pose loss reaches the keypoints only through the PnP solver.
  double lambda_reproj = 0.0;
  double reproj_scale_px = 16.0;
  std::array<double, kMaxStages> stage_weights{0.5, 0.75, 1.0, 1.0};  // omega_l

  // ---- Training (paper IV-A) ----
  double lr = 2e-4, weight_decay = 1e-6;
  int batch = 4, epochs = 40;
  int coarse_only_epochs = 0;  // epochs training the coarse branch alone before end-to-end training

  static ModelConfig paper();                                  // the defaults above
  static ModelConfig small();                                  // trains on 2 CPU cores
  static Result<ModelConfig> preset(const std::string& name);  // "paper" | "small"

  Status validate() const;
  // "key = value" lines (every field), readable by parse(); unknown keys and bad values are errors.
  std::string to_text() const;
  static Result<ModelConfig> parse(const std::string& text, const ModelConfig& base = paper());
};

}  // namespace i2p::model
