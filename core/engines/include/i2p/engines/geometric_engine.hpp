// The weights-free, depth-guided engine ("geometric"): the depth prior lifts the image to a surface in the
// camera frame (the paper's RMDE surface points, Sec. III-B: p = D(u,v) [r_x, r_y, 1]), which is aligned to the
// LiDAR cloud by a global bird's-eye-view search over heading and ground-plane translation, a slide search along
// the optical axis scored by projected edges, then a robust Gauss-Newton refinement that absorbs the prior's
// global scale and smooth scale-field error, chosen among starts by the prior's agreement (more starts, slid
// along the optical axis, turned, or further peaks of the search, when the prior disagrees with the winner;
// turned starts also where the scale field can absorb a turn, slid ones where the prior agrees only just),
// then a projective edge term.
//
// Precondition (gravity alignment): the cloud's y axis is the camera's y axis (down), up to a small tilt, as in
// the KITTI protocol and for any cloud levelled by an IMU; the heading and the ground-plane offset are free.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "i2p/engines/engine.hpp"

namespace i2p::engines {

struct GeometricSettings {
  // Lifting: one surface point per lift_stride_px pixels with confidence >= min_confidence and depth within
  // [min_depth_m, max_depth_m] (skips sky and unreliable pixels).
  int lift_stride_px = 2;
  float min_confidence = 0.3f;
  float min_depth_m = 1.0f, max_depth_m = 50.0f;
  // Edge-preserving smoothing of the prior before lifting where its pixel noise is above lift_smooth_above_noise
  // in log depth (LiftSettings::smooth_px / smooth_log / smooth_above_noise; lift_smooth_px 0: off). Pixel noise
  // biases the ICP forward (surface_lifting.hpp); smoothing a prior that has little costs its fine structure
  // (forced on for every sample, in a version without the border rule: KITTI x 50 --seed 3 successes' median
  // RTE 0.041 -> 0.059 m; synthetic --seed 7 lost a scene), hence the threshold: between the default simulated
  // prior's 0.012-0.015 and KITTI's 0.015-0.019 on one side and the poor prior's 0.024-0.030 on the other
  // (--seed 7 and 11 / 0 and 7, x 200).
  // Measured 2026-12-15 (i2p-eval --threads 2; off -> on), poor prior x 200: --seed 7 Acc 85.0 -> 86.0 %,
  // successes' median RTE 0.358 -> 0.250 m, failures / successes flagged 90.0 / 7.6 -> 92.9 / 2.9 %;
  // --seed 11 82.0 -> 86.0 %, 88.9 / 4.3 -> 92.9 / 3.5 %; --seed 21 84.0 -> 90.0 %, 96.9 / 8.3 -> 90.0 / 5.0 %;
  // --seed 31 86.0 -> 86.5 %, 89.3 / 5.8 -> 81.5 / 3.5 %; KITTI x 50 --seed 7 at the poor prior: Acc 74.5 ->
  // 76.5 %, successes' median RTE 0.522 -> 0.349 m, successes flagged 18.1 -> 6.5 % (every failure flagged
  // both), median latency 166 -> 142 ms. The default prior and KITTI's stay below the threshold: their poses
  // are unchanged. In the version without the border rule, a spatial std of 5 px was mixed (poor --seed 7 /
  // 11 Acc 86.0 / 89.5 % against 88.0 / 88.0 % at 2.5 px, lift 7-8 ms against 3) and a range std of 0.1
  // worse (--seed 11 85.5 % against 88.0 %).
  double lift_smooth_px = 2.5, lift_smooth_log = 0.2, lift_smooth_above_noise = 0.021;
  // Global search: occupancy of "structure" (height above the ground in [band_low_m, band_high_m]) rasterised in
  // bird's-eye view with bev_cell_m cells on a bev_size^2 grid, correlated by FFT for every heading bin.
  double bev_cell_m = 1.0;
  int bev_size = 128;
  double yaw_step_deg = 4.0;
  double search_radius_m = 15.0;  // |translation| on the ground plane; the KITTI protocol's +-10 m needs 14.1
  double band_low_m = 0.3, band_high_m = 3.0;
  double bev_blur_cells = 1.0;
  double bev_highpass_cells = 2.5;  // the map minus its blur at this scale (0: off)
  int candidates = 6;             // hypotheses refined after the global search
  // Slide search after the candidates: shifts of the chosen pose along the camera's optical axis within
  // +-slide_search_m (slide_step_m apart), scored by the edge chamfer (0: off). Streets let the ICP settle
  // metres along the axis; projected occluding edges (poles, trees, car ends) do not slide with it.
  double slide_search_m = 6.0, slide_step_m = 0.5;
  // Starts refined in full: the chosen candidate, its slide when it moved, and the next distinct candidates by
  // fitness up to final_candidates (a street seen the other way round fits nearly as well); the one the prior
  // agrees with most (with its estimated scale) wins and gets the edge refinement. 3 rather than 2: held-out
  // KITTI --seed 3 x 50 90.5 -> 91.5 %, synthetic --seed 11 x 200 poor prior 67.0 -> 68.5 % (default prior
  // unchanged at 96 %), about +8 ms; 4 gave no more.
  int final_candidates = 3;
  int screen_points = 1000, screen_iterations = 10;  // the ICP that screens those starts
  // Rescue: when the screened winner's prior agreement is below min_agreement, up to rescue_starts more starts
  // are screened the same way: the winner slid along the optical axis by -1, +1, -2, +2, -4, +4, ... x
  // rescue_slide_m (rescue_slides of them), the winner turned by -+rescue_yaw_deg about the camera centre, then
  // the remaining candidates by fitness (rescue_starts 0: off). Each start first gets a candidate's quick
  // refinement (candidate_iterations on candidate_points) and is screened in full only when the prior then
  // agrees with it within rescue_quick_slack of the winner (negative: every start in full). Acc without ->
  // with the slides and candidates (6 starts, 2026-12-14): synthetic --seed 7 x 200 96.0 -> 99.0 %, held-out
  // --seed 11 96.0 -> 96.5 %; KITTI x 50 --seed 7 92.0 -> 94.5 %, --seed 0 80.5 -> 93.0 %, --seed 3 91.5 ->
  // 93.5 %; adding the turns (8 starts): KITTI --seed 7 94.5 -> 98.0 %, --seed 3 93.5 -> 96.0 %, the others
  // unchanged. It runs where the prior doubts the winner (today: synthetic --seed 7 5 of 200 samples, KITTI
  // --seed 7 36 of 200, whose agreement sits nearer the threshold; ~40 ms median each). A rescued start
  // replaces the winner only when its agreement is higher by rescue_margin (gains under 0.06 were as often
  // worse poses as better ones: synthetic --seed 7, 11 and KITTI --seed 0, 84 rescues).
  // Slides of 1.5, 3 and 6 m (were 3 and 6 m; 10 starts, were 8) with the quick refinement first (was every
  // start in full), all else today's: KITTI frame 000001 (a straight road between hedges) stopped 1-1.9 m off
  // on 16 of its 50 --seed 7 samples (yaw +1.5-2 deg, 1.2 m back: the prior agrees 0.64-0.69 there, 0.80 near
  // the truth) and 1.5 m slides reach the truth's basin: KITTI x 50 --seed 7 RTE 0.261 -> 0.188 m, successes
  // flagged 11 -> 0, --seed 0 0.297 -> 0.281 m, Acc 100 / 99.0 % both; synthetic --seed 7 and the poor prior
  // unchanged (100 / 85.0 %). The quick refinement halves the stage (KITTI median 80 -> 38 ms) at the same
  // poses; slack 0 lost a poor-prior scene.
  int rescue_starts = 10, rescue_slides = 6;
  double rescue_slide_m = 1.5, rescue_yaw_deg = 4.0, rescue_margin = 0.06, rescue_quick_slack = 0.05;
  // Wider rescue: when the prior still doubts the winner after the rescue, the global search's next
  // rescue_peaks peaks (beyond `candidates`: a heading or street position the first ones missed) are refined
  // like candidates and the distinct ones the prior agrees with within rescue_quick_slack of the winner are
  // screened the same way, with rescue_margin (0: off; the slack test, new today, cut the stage's median on
  // the poor prior 27 -> 9 ms at the same Acc, KITTI x 50 --seed 7 / 0 poses unchanged). With the error
  // model at 0.06 (below): KITTI x 50 --seed 7 Acc 98.5 -> 99.5 % (000000 #29, 148 deg off, and 000001 #29,
  // 2.2 m off), --seed 0 / 3 unchanged (93.5 / 96.5 %); synthetic --seed 7 unchanged (99.0 %), --seed 11 96.5
  // -> 97.0 %, poor prior 71.5 -> 72.0 %; 6 peaks gave the same on KITTI --seed 7 at a p95 of 236 against
  // 178 ms. With today's 0.03: KITTI --seed 7 98.0 -> 99.0 %, --seed 0 97.0 % both. It runs where the prior
  // still doubts the winner: KITTI 33 of 200 (frame 000001's agreement sits low), synthetic 4; ~20-30 ms.
  int rescue_peaks = 3;
  // Turn check: when the screened winner's heading is weakly held apart from the scale field (its variance
  // inflation in the ICP's normal equations >= turn_check_vif: a facade seen head-on, which the field can tilt
  // back), the winner turned by -+rescue_yaw_deg is screened even where the prior agrees, and replaces it when the
  // prior agrees more by turn_check_margin. With the error model at 0.06: KITTI 000000 x 50, --seed 0 / 3 / 7:
  // Acc 80 -> 88 / 98 -> 100 / 98 -> 100 %; 6 and 8 deg turns were worse (80 and 88-92 %). With today's 0.03,
  // KITTI x 50 (4 frames): --seed 7 98.5 -> 99.0 %, --seed 0 95.0 -> 97.0 %. At 0.06 the synthetic scenes
  // stayed below 12 (3-10); at 0.03 it ran on 15 of the 200 synthetic --seed 7 samples and on KITTI 36 of
  // frame 000000's 50 and 11 of 000003's; with today's normals on 35 synthetic and 43 KITTI samples (42 of
  // them frame 000000's). About 16-23 ms where it runs.
  double turn_check_vif = 12.0, turn_check_margin = 0.0;
  // Slide check: when the screened winner's prior agreement is at least min_agreement but below
  // slide_check_below, the winner slid by -+slide_check_m along the optical axis gets candidate_iterations ICP
  // steps on candidate_points points; a slide the prior then agrees with more is screened in full and replaces
  // the winner when the prior agrees more by rescue_margin (min_agreement or less: off). A street can hold
  // the ICP 2-3 m along the road where the prior still agrees, though less than at the truth (synthetic
  // 000032 of --seed 7: 0.81 there, 0.94 at the truth). Synthetic --seed 7 x 200 Acc 99.5 -> 100 %,
  // RTE 0.137 -> 0.125 m; --seed 11, the poor prior and KITTI x 50 --seed 7 / 0 / 3 Acc unchanged (KITTI
  // --seed 0 RTE 0.299 -> 0.297 m, the others' means the same). About 5 ms where
  // it runs: 29 of the 200 synthetic samples, about half of the KITTI ones (their agreement sits lower).
  double slide_check_below = 0.85, slide_check_m = 3.0;
  bool global_search = true;      // false: refine only the input's initial guess (T_cam_cloud_init)
  // Refinement: Gauss-Newton on point-to-plane residuals from surface points to their nearest LiDAR points,
  // confidence-weighted, with the prior's error model (sigma = prior_sigma_rel * depth along the pixel's ray, plus
  // prior_sigma0_m), Huber at huber_sigma, residuals beyond gate_sigma dropped, and a metric correspondence gate
  // shrinking from icp_gate_start_m to icp_gate_end_m (both scaled by depth / 10 m beyond 10 m).
  // prior_sigma_rel is the error left once the scale and the field are estimated (noise and what the field
  // misses), not the prior's raw error: 0.03 rather than 0.06 puts Huber and the gate where the residuals are
  // (all measured with today's other defaults, 0.06 -> 0.03): synthetic --seed 7 x 200 RTE 0.246 -> 0.181 m,
  // RRE 0.52 -> 0.42 deg, Acc 99.0 % both; --seed 11 97.0 -> 99.0 %; poor prior 72.0 -> 82.0 %; KITTI x 50
  // --seed 7 100 -> 99.0 %, --seed 0 95.5 -> 97.0 %, --seed 3 97.0 -> 97.5 %, successes' median RTE 0.20 ->
  // 0.18 m (--seed 7). 0.04 and 0.025 were worse on the held-out sets (KITTI --seed 0: 93.0 / 95.5 %), 0.02
  // lost a synthetic scene by 16 m. From the true pose (synthetic --seed 7 x 100, ICP and edge term) the RTE
  // falls 0.213 -> 0.161 m.
  // LiDAR normals (point-to-plane): PCA of normal_neighbours nearest points; a point whose neighbourhood is a
  // line (middle eigenvalue < normal_min_ratio x the largest: one scan ring) is skipped. 10 neighbours and no
  // test let far points take arbitrary normals across their ring; 20 and 0.05 (measured with today's other
  // defaults): synthetic --seed 7 x 200 RTE 0.181 -> 0.137 m, Acc 99.0 -> 99.5 %; KITTI x 50 --seed 7 RTE
  // 0.363 -> 0.261 m (successes' median 0.177 -> 0.124 m), Acc 99.0 -> 100 %; from the true pose (synthetic
  // x 100) 0.161 -> 0.132 m. 30 neighbours, 0.02 or 0.08, or also dropping non-planar neighbourhoods gave
  // the same within 0.005 m.
  int normal_neighbours = 20;
  double normal_min_ratio = 0.05;
  int candidate_iterations = 4, candidate_points = 500;
  int icp_points = 1000;  // ICP points of the final (projective) refinement
  double icp_gate_start_m = 2.0, icp_gate_end_m = 0.4;
  double prior_sigma_rel = 0.03, prior_sigma0_m = 0.05, huber_sigma = 1.5, gate_sigma = 4.0;
  bool estimate_scale = true;
  // A smooth field of the prior's log-scale error over the image: scale_grid_cols x scale_grid_rows nodes,
  // bilinear between them, each with a zero-mean Gaussian prior of scale_field_log_std and the same std on the
  // difference of neighbours (UniDepth-like errors are smooth in the image, not one number).
  bool smooth_scale = true;
  int scale_grid_cols = 7, scale_grid_rows = 5;
  double scale_field_log_std = 0.03;
  // Projective refinement of the winner: edge_iterations joint steps of the ICP (on icp_points surface points),
  // the edge term (the distance, px, from the cloud's projected occluding edges to the prior's depth edges,
  // |grad log D| >= edge_log_gradient per px) and the depth term below. 14 steps rather than 10 and 1000 ICP
  // points rather than 2000 came with the depth term (which converges slower and makes the ICP's share matter
  // less): with them the stage costs what it did before (~18-20 ms).
  int edge_iterations = 14;
  // Depth term (2D-3D, dense): up to depth_term_points LiDAR points visible under the pose (none with a point
  // nearer by 25 % + 0.5 m within depth_term_window_px: background seen between the rings of a nearer object)
  // compared in log depth with the prior at their pixels, where |grad log D| <= depth_term_max_gradient per px,
  // weighted by depth_term_weight against the error model (0: off). Its correspondences need no nearest-neighbour
  // search, which on the simulated prior's noise biases the ICP forward. Measured 2026-12-15 (i2p-eval
  // --threads 2, each against today's engine without it, the four settings together): synthetic --seed 7 x 200
  // RTE 0.125 -> 0.104 m, RRE 0.41 -> 0.23 deg; --seed 11 0.115 -> 0.105 m; poor prior Acc 85.0 % both, RRE
  // 1.40 -> 0.94 deg; KITTI x 50 --seed 7 RTE 0.188 -> 0.115 m (successes' median 0.120 -> 0.042 m), RRE 0.60
  // -> 0.39 deg, Acc 100 % both; --seed 0 0.257 -> 0.240 m, Acc 99.0 % both; --seed 3 0.160 -> 0.090 m.
  // Weight 0.3 / 1.0: synthetic 0.117 / 0.121 m (10 steps); a 0.1 / 0.05 gradient limit: 0.117 / 0.130 m.
  double depth_term_weight = 0.6, depth_term_max_gradient = 0.2;
  int depth_term_points = 2000, depth_term_window_px = 2;
  double edge_log_gradient = 0.05;
  float edge_truncate_px = 12.0f;
  double edge_sigma_px = 1.5, edge_huber_px = 3.0, edge_weight = 1.0;
  // Where the input names the scanner's origin (RegistrationInput::scanner_origin_cam_m), each contour point is
  // placed between its two returns as the scanner saw them, not as the camera does: seen from a camera 0.27 m
  // ahead, the scanner's first background return beside an object lies inside the object's silhouette, which
  // shrinks the contours and pulls the pose forward. From the true pose, synthetic x 200, --seed 7 / --seed 3:
  // forward bias +0.109 / +0.102 -> +0.031 / +0.021 m, successes' RTE 0.249 / 0.266 -> 0.206 / 0.222 m
  // (false: the camera centre is the viewpoint).
  bool edge_scanner_origin = true;
  double min_scale = 0.8, max_scale = 1.25;
  // Diagnostics: fitness = share of surface points within inlier_m of the cloud after refinement. The search's
  // stages judge a pose by the independent prior agreement (verification.hpp: the cloud's visible non-ground
  // points projected with the pose, depth within max(0.5 m, 10 %) of the prior, the cloud's depths scaled by the
  // estimated scale field first): the rescue runs below min_agreement, the slide and turn checks above it.
  // 0.70 was chosen on held-out sets (synthetic --seed 11 --count 200 and KITTI --perturbations 50 --seed 3).
  double inlier_m = 0.4;
  double min_agreement = 0.70;
  // Correct the prior by the estimated scale field too, not only its mean (measured on synthetic --seed 11 x 100 at
  // 0.65: successes flagged 3.1 -> 1.0 % on the default prior, 54.9 -> 33.8 % on the poor one).
  bool agreement_uses_field = true;
  // The confident flag. A result is confident when the prior agreement was tested on at least
  // min_agreement_points points and the failure score
  //   z = flag_bias + flag_w_agreement a + flag_w_turned a_turned / a + flag_w_slid a_slid / a
  //       + flag_w_rival a_rival / a + flag_w_fitness fitness + flag_w_log_yaw_vif ln(yaw_vif)
  // is below 0, where a is the final pose's agreement, a_turned the higher of the agreements with the pose turned
  // by -+flag_turn_deg about the camera's y axis and a_slid with it slid by -+flag_slide_m along the optical axis
  // (same scale field: how sharp the agreement's peak is; a facade seen head-on or a street is flat along it),
  // a_rival the highest screening agreement of a screened start that ended >= 2 m or >= 4 deg from the result
  // (a near tie between distinct poses), fitness the ICP's and yaw_vif the heading's variance inflation (how
  // much the scale field can absorb a turn). The agreement alone cannot tell a noisy prior's correct pose from a
  // wrong one: the poor prior's correct poses agree 0.6-0.75. A logistic regression (class-balanced) on
  // held-out sets, none of make bench's: synthetic --seed 11 / 21 / 31 --count 200 at the poor prior and
  // --seed 11 / 21 at the default one, KITTI --perturbations 50 --seed 0 / 3 / 21; bias moved so that 90 % of
  // those sets' 98 failures score >= 0. On make bench's poor set (--seed 7) it flags 90.0 % of the failures and
  // 7.6 % of the successes, where the agreement alone at 0.70 flagged 86.7 % and 17.6 %. The agreement alone
  // is flag_bias = min_agreement, flag_w_agreement = -1 and the other weights 0.
  int min_agreement_points = 100;
  double flag_bias = -1.3844, flag_w_agreement = -13.5439, flag_w_turned = 5.5906, flag_w_slid = 7.7461;
  double flag_w_rival = 2.4928, flag_w_fitness = -4.5336, flag_w_log_yaw_vif = 0.5390;
  double flag_turn_deg = 5.0, flag_slide_m = 1.0;
  // Diagnostic: compute every term of the failure score (no early decision; ~2 ms more) and return them in
  // RegistrationResult::diagnostics as flag_agreement, flag_turned, flag_slid, flag_rival, flag_fitness and
  // flag_log_yaw_vif (the raw a, a_turned, a_slid, a_rival, fitness, ln(yaw_vif); the flag is the same). What
  // tools/fit_flag.py refits the flag_ weights from (i2p-eval --set record_flag_features=true --csv ...).
  bool record_flag_features = false;
};

// Sets one field by its name in this struct ("edge_weight", "candidates", ...) from text; INVALID_ARGUMENT naming
// the key when it is unknown or the value does not parse as the field's type.
Status set_geometric_setting(GeometricSettings& settings, const std::string& key, const std::string& value);
// The defaults with "key=value" overrides applied in order; INVALID_ARGUMENT naming the first bad one.
Result<GeometricSettings> parse_geometric_settings(const std::vector<std::string>& overrides);
// Every field as "key = value" lines (the effective configuration; the names set_geometric_setting accepts).
std::string geometric_settings_text(const GeometricSettings& settings);

std::unique_ptr<Engine> make_geometric_engine(const GeometricSettings& settings = {});

}  // namespace i2p::engines
