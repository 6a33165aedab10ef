// The weights-free, depth-guided engine ("geometric"): the depth prior lifts the image to a surface in the
// camera frame (the paper's RMDE surface points, Sec. III-B: p = D(u,v) [r_x, r_y, 1]), which is aligned to
// the LiDAR cloud by a global bird's-eye-view search over heading and ground-plane translation, a slide
// search along the optical axis scored by projected edges, then a robust Gauss-Newton refinement that absorbs
// the prior's global scale and smooth scale-field error, chosen among starts by the prior's agreement (more
// starts, slid along the optical axis, turned, or further peaks of the search, when the prior disagrees with
// the winner; turned starts also where the scale field can absorb a turn, slid ones where the prior agrees
// only just), then a projective edge term.
//
// Precondition (gravity alignment): the cloud's y axis is the camera's y axis (down), up to a small tilt, as
// in the KITTI protocol and for any cloud levelled by an IMU; the heading and the ground-plane offset are
// free.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "i2p/engines/engine.hpp"

namespace i2p::engines {

// Every field has one line of contract and unit; why each default is what it is, with the measurements, is in
// docs/geometric-engine.md ("Why the defaults"). Fields are set by name (set_geometric_setting below).
struct GeometricSettings {
  // ---- lift (geometric/surface.hpp): the prior to camera-frame surface points
  int lift_stride_px = 2;       // one surface point every lift_stride_px pixels in both directions
  float min_confidence = 0.3f;  // pixels of lower prior confidence are not lifted (0..1)
  float min_depth_m = 1.0f, max_depth_m = 50.0f;  // prior depths outside [min, max] (m) are not lifted
  // Edge-preserving smoothing before lifting where the prior's pixel noise (robust std of log depth against
  // its neighbours) is above lift_smooth_above_noise: spatial std lift_smooth_px (px, 0: off), range std
  // lift_smooth_log (log depth).
  double lift_smooth_px = 2.5, lift_smooth_log = 0.2, lift_smooth_above_noise = 0.021;
  // Where the input names the scanner's origin and its highest beam (RegistrationInput), surface points more
  // than this above that beam, seen from the origin, are not lifted: the scanner saw nothing there (deg;
  // negative: every point is lifted). Off by default: measured at 0.5, docs/geometric-engine.md.
  double scanner_top_margin_deg = -1;

  // ---- search (solvers/bev_search.hpp): heading and ground-plane offset by bird's-eye-view correlation
  bool global_search = true;  // false: refine only the input's initial guess (T_cam_cloud_init)
  double band_low_m = 0.3,
         band_high_m = 3.0;   // "structure": height above each one's ground in [low, high] (m)
  double bev_cell_m = 1.0;    // raster cell (m)
  int bev_size = 128;         // raster cells per side
  double yaw_step_deg = 4.0;  // heading bin (deg)
  double search_radius_m =
      15.0;                     // |offset| searched on the ground plane (m); the protocol's +-10 m needs 14.1
  double bev_blur_cells = 1.0;  // Gaussian blur of both rasters (cells)
  double bev_highpass_cells = 2.5;  // the cloud's raster minus its blur at this scale (cells; 0: off)
  // The search also at the surface's scales 1 -+ this (the prior's global scale error; 0: at 1 only), the
  // peaks of the three pooled (solvers::bev_search_scaled). Off by default: BENCHMARK.md, "The search at
  // three scales".
  double search_scale_step = 0;
  int candidates = 6;    // peaks refined as candidates
  int rescue_peaks = 3;  // further peaks kept for the wider rescue (0: off)

  // ---- icp (geometric/scaled_icp.hpp): point-to-plane Gauss-Newton with the prior's error model
  int candidate_iterations = 4,
      candidate_points = 500;  // a candidate's (quick) refinement: steps, surface points
  int screen_iterations = 10, screen_points = 1000;  // a screened start's refinement: steps, surface points
  int icp_points = 1000;                             // surface points of the final (projective) refinement
  double icp_gate_start_m = 2.0,
         icp_gate_end_m = 0.4;  // correspondence gate over the steps (m, x depth/10 m beyond 10 m)
  // Residual sigma = prior_sigma_rel x depth along the pixel's ray (+) prior_sigma0_m (m): the error left
  // once scale and field are estimated, not the prior's raw error.
  double prior_sigma_rel = 0.03, prior_sigma0_m = 0.05;
  double huber_sigma = 1.5, gate_sigma = 4.0;  // Huber threshold and gate, in units of sigma
  int normal_neighbours = 20;                  // LiDAR normals by PCA of this many nearest points
  double normal_min_ratio = 0.05;  // no normal where the middle eigenvalue < this x the largest (a ring)
  bool estimate_scale = true;      // estimate the prior's global log scale s_0
  double min_scale = 0.8, max_scale = 1.25;  // bounds of the global scale k = exp(s_0)
  // The quick and screening refinements (not the final, projective one): at a step where s_0's variance
  // inflation against the pose (from the normal equations) exceeds scale_hold_vif, s_0 gets a
  // Gaussian prior of scale_hold_log_std (log) about the prior's own metric scale. On a road with little
  // but the ground and trees the scale trades against the translation along the axis and drifts the pose
  // forward. 0: never (the default; 20 is the measured setting, BENCHMARK.md "The scale hold").
  double scale_hold_vif = 0, scale_hold_log_std = 0.01;
  bool smooth_scale = true;                      // estimate a smooth log-scale field over the image too
  int scale_grid_cols = 7, scale_grid_rows = 5;  // the field's nodes (bilinear between them)
  double scale_field_log_std = 0.03;  // Gaussian prior of each node and of neighbours' difference (log)
  double inlier_m = 0.4;  // fitness: share of structure points within this of the cloud (m, x depth/10 m)

  // ---- screening (geometric/start_screening.hpp): starts refined in full, chosen by the prior's agreement
  double slide_search_m = 6.0,
         slide_step_m =
             0.5;  // the best candidate slid along the optical axis to the lowest edge chamfer (m; 0: off)
  int final_candidates = 3;  // starts screened first: the best candidate, its slide, the next distinct ones
  double min_agreement = 0.70;       // below: the rescue runs; at or above: the turn and slide checks may
  bool agreement_uses_field = true;  // the agreement corrects the prior by the scale field, not only s_0
  int rescue_starts = 10;            // the rescue's starts at most (0: off)
  int rescue_slides = 6;             // of them slides by -+1, -+2, -+4 x rescue_slide_m
  double rescue_slide_m = 1.5;       // (m)
  double rescue_yaw_deg = 4.0;       // the rescue's and the turn check's turns about the camera (deg)
  double rescue_margin = 0.06;       // a rescued start wins only by this much more agreement
  double rescue_quick_slack =
      0.05;  // screened in full only within this of the winner's agreement (< 0: every start)
  // Scaled rescue (after the verdict, where it is not confident): the global search again at the surface's
  // scales 1 -+ this, its `candidates` strongest peaks refined and screened like the wider rescue's; a new
  // winner is refined and judged again with the stricter flag of flag_rescued_margin (0: off).
  double rescue_scale_step = 0.06;
  double turn_check_vif = 12.0;     // turn check where the heading's variance inflation is at least this
  double turn_check_margin = 0.0;   // a turned start wins by this much more agreement
  double slide_check_below = 0.85;  // slide check where the agreement is in [min_agreement, this)
  double slide_check_m = 3.0;       // its slides (m)
  // Corridor search (after the checks): the winner's agreement profile along the optical axis (geometric/
  // confidence.hpp axis_profile, slides -+corridor_step_m, -+2 corridor_step_m, .. <= axis_check_range_m). A
  // road's walls and hedges can hold the ICP metres from the sign or post that places it; where the prior
  // agrees clearly more with a slide than with the winner, the slide is refined and screened.
  int corridor_starts = 2;        // the profile's highest local maxima tried at most (0: off)
  double corridor_step_m = 2.0;   // the profile's step (m)
  double corridor_gain = 0.02;    // a maximum is tried where it agrees by this much more than the winner
  double corridor_margin = 0.01;  // a tried slide, once screened, wins by this much more agreement
  double corridor_confident_gain =
      0.10;  // a winner that moved by less than this (screening agreement) is ambiguous_along_axis
  int corridor_projected = 4000;  // structure points projected per slide of the profile at most
  // Axis climb (after the final refinement): the pose slid -+this (m) is refined again where the prior agrees
  // more with the slide, and kept where it then agrees more (0: off).
  double axis_climb_m = 1.0;

  // ---- projective (geometric/projective_terms.hpp): edge and depth terms of the final refinement
  int edge_iterations = 14;         // joint steps of ICP, edge and depth terms (0: one plain ICP step)
  double edge_log_gradient = 0.05;  // prior depth edges: |d log D / du| >= this per px
  float edge_truncate_px = 12.0f;   // distance to the nearest edge is truncated here (px)
  double edge_sigma_px = 1.5, edge_huber_px = 3.0,
         edge_weight = 1.0;  // the edge residual's sigma, Huber (px), weight
  bool edge_scanner_origin =
      true;  // contour points between the returns as the scanner saw them (else the camera)
  double depth_term_weight = 0.6;        // weight of the depth term against the error model (0: off)
  double depth_term_max_gradient = 0.2;  // its pixels: |grad log D| <= this per px
  int depth_term_points = 2000;          // its LiDAR points at most
  int depth_term_window_px = 2;  // a point with one nearer by 25 % + 0.5 m within this window is hidden (px)

  // ---- flag (geometric/confidence.hpp): the confident flag's failure score
  //   z = flag_bias + flag_w_agreement a + flag_w_turned a_turned / a + flag_w_slid a_slid / a
  //       + flag_w_slid_excess max(0, a_slid / a - flag_slid_knot) + flag_w_rival a_rival / a
  //       + flag_w_fitness fitness + flag_w_log_yaw_vif ln(yaw_vif)
  // confident when z < 0, a >= flag_min_agreement and a was tested on at least min_agreement_points points.
  // a_turned / a_slid: the higher agreement of the pose turned by -+flag_turn_deg / slid by -+flag_slide_m
  // (no refinement); a_rival: the best screened agreement of a start that ended >= 2 m or >= 4 deg away;
  // yaw_vif: the final refinement's (IcpResult, geometric/scaled_icp.hpp). The agreement alone is
  // flag_bias = min_agreement, flag_w_agreement = -1, other weights 0. Fitted by
  // tools/fit_flag.py --failures 0.95 on the fit seeds (every scene family x fitted prior model x level of
  // --seed 4242, 4243 and 4244 --count 100, KITTI --seed 5 x 50 with each fitted prior model);
  // docs/geometric-engine.md.
  int min_agreement_points = 100;
  // The score's floor: a pose the prior agrees with on fewer than this share of the tested points is not
  // confident whatever its score (reason prior_disagrees); the score was fitted where agreements are high.
  double flag_min_agreement = 0.5;
  double flag_bias = -0.8044, flag_w_agreement = -10.4637, flag_w_turned = 4.0049, flag_w_slid = 3.9222;
  double flag_w_rival = 4.5789, flag_w_fitness = -2.1217, flag_w_log_yaw_vif = 0.4807;
  double flag_w_slid_excess = 62.1729;
  double flag_turn_deg = 5.0, flag_slide_m = 1.0;
  double flag_slid_knot = 0.97;  // a_slid / a above this: the agreement's peak along the axis is flat
  // A pose the scaled rescue found is confident only where z < -flag_rescued_margin (which pose the prior
  // prefers depended on its scale; the score was fitted on other poses); negative: never confident.
  double flag_rescued_margin = 1.0;
  // Axis check (geometric/confidence.hpp, ambiguous_along_axis), on poses the score calls confident: the pose
  // slid along the camera's optical axis by -+d, d = axis_check_min_m, + axis_check_step_m, .. <=
  // axis_check_range_m (m; the range is twice the protocol's largest camera offset), same scale field, no
  // refinement; when one agrees within axis_check_margin (share) of the pose, the prior cannot tell where
  // along the road the camera is: not confident, reason ambiguous_along_axis. axis_check_range_m = 0: off.
  double axis_check_min_m = 3.0, axis_check_step_m = 3.0, axis_check_range_m = 27.0;
  double axis_check_margin = 0.01;
  int axis_check_points = 2000;     // cloud points tested per slide at most
  int axis_check_projected = 8000;  // structure points projected per slide at most (0: all)
  // Self-similarity check (geometric/self_similarity.hpp), on poses the score and the axis check call
  // confident: the cloud's structure points in the camera's view moved by the axis check's slides along the
  // optical axis; where at least self_similar_share of them lie on the cloud again (within
  // self_similar_tolerance_m, x depth / 10 m beyond 10 m) after one slide, the scene itself is the same along
  // the axis: not confident, reason ambiguous_along_axis. A property of the scan, not of the prior. 0: off.
  double self_similar_share = 0.995;
  double self_similar_tolerance_m = 0.15;
  int self_similar_points = 300;  // points tested per slide at most
  // Image check (geometric/image_check.hpp), on poses the score and the axis check call confident: where the
  // image's vertical edges fit the cloud's near occluding contours better, by at least this share of their
  // mean relative distance, with the pose slid -+2 to 3 m along the optical axis, the image doubts the
  // position along the road: not confident, reason ambiguous_along_axis. 0: off.
  double image_check_gain = 0.0;
  // Facing check (geometric/facing_agreement.hpp), last, on poses every other check calls confident: the
  // prior's agreement on the cloud's surfaces that face the camera (posts, signs, trunks, the backs of
  // vehicles), drawn towards 0.5 where few are seen (facing_term); below this share the prior disagrees with
  // where along the road the pose puts the camera: not confident, reason prior_disagrees, diagnostic
  // facing_vetoed 1. 0: off (why it is off: docs/geometric-engine.md, stage facing_check).
  double facing_check_min = 0.0;
  // Coverage check (geometric/prior_coverage.hpp), on poses the checks above call confident and inputs that
  // say where the scanner sat and its top beam: the share of the prior's near structure (within 30 m, below
  // that beam) that a visible cloud point under the pose agrees with. Below this share, of at least 100
  // cells tested, the pose looks away from what the camera saw (turned into a field, across the road): not
  // confident, reason prior_disagrees, diagnostic coverage_vetoed 1. 0: off (measured at 0.55; why it is
  // off: docs/geometric-engine.md, stage coverage_check).
  double coverage_check_min = 0.0;
  // Compute every term (no early decision, a few ms more) and return them in RegistrationResult::diagnostics
  // (flag_says_confident's list, tools/fit_flag.py's input), with image_axis_gain where the image check can
  // measure it, axis_self_similarity, the facing check's facing_share, facing_tested and facing_term, and the
  // coverage check's coverage_share and coverage_tested.
  bool record_flag_features = false;
};

// Sets one field by its name in this struct ("edge_weight", "candidates", ...) from text; INVALID_ARGUMENT
// naming the key when it is unknown or the value does not parse as the field's type.
Status set_geometric_setting(GeometricSettings& settings, const std::string& key, const std::string& value);
// The defaults with "key=value" overrides applied in order; INVALID_ARGUMENT naming the first bad one.
Result<GeometricSettings> parse_geometric_settings(const std::vector<std::string>& overrides);
// Every field as "key = value" lines (the effective configuration; the names set_geometric_setting accepts).
std::string geometric_settings_text(const GeometricSettings& settings);

std::unique_ptr<Engine> make_geometric_engine(const GeometricSettings& settings = {});

}  // namespace i2p::engines
