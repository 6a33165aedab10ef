// The geometric engine's pipeline (geometric_engine.hpp): each stage is a unit of its own under geometric/
// (lifting, the bird's-eye-view search in solvers/, the scaled ICP, the projective terms, the screening of
// starts, the confidence model); this file runs them in order and records each stage's time.
#include "i2p/engines/geometric_engine.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>

#include "geometric/confidence.hpp"
#include "geometric/facing_agreement.hpp"
#include "geometric/image_check.hpp"
#include "geometric/pose_moves.hpp"
#include "geometric/prior_coverage.hpp"
#include "geometric/projective_terms.hpp"
#include "geometric/scaled_icp.hpp"
#include "geometric/self_similarity.hpp"
#include "geometric/start_screening.hpp"
#include "geometric/surface.hpp"
#include "i2p/engines/surface_lifting.hpp"
#include "i2p/solvers/bev_search.hpp"
#include "i2p/solvers/point_index.hpp"

namespace i2p::engines {

namespace {

using namespace geometric;
using Clock = std::chrono::steady_clock;

// Where the scaled rescue replaced the winner: 2 if the new winner's verdict passed (the flag at
// flag_rescued_margin; where that is negative, the plain flag, and the result is still not confident), 1 if
// not.
constexpr const char* kDiagnosticScaleRescued = "scale_rescued";

// The global search runs only where both structure bands hold at least this many points.
constexpr size_t kMinBandPoints = 20;

double us_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
}

// The pose of a search peak: the camera at the peak's ground-plane position, heading its yaw, at height ty.
geometry::Pose peak_pose(const solvers::BevPeak& h, double ty) {
  // Y = R^T (X - t)  =>  the camera centre in the cloud frame is u = -R^T t, so t = -R u.
  const geometry::Pose R = geometry::Pose::from_yaw_y(h.yaw, Eigen::Vector3d::Zero());
  const Eigen::Vector3d t = -(R * Eigen::Vector3d(h.u.x(), 0, h.u.y()));
  return geometry::Pose(R.quaternion(), Eigen::Vector3d(t.x(), ty, t.z()));
}

// The (x, z) positions of the points between band_low_m and band_high_m above their ground (y down), with
// their weights (`weights` null: 1 each).
void structure_band(const Eigen::Matrix3Xf& points, const Eigen::VectorXf* weights, double ground_y,
                    const GeometricSettings& s, std::vector<Eigen::Vector2f>& xz, std::vector<float>& w) {
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    const double h = ground_y - points(1, i);
    if (h >= s.band_low_m && h <= s.band_high_m) {
      xz.emplace_back(points(0, i), points(2, i));
      w.push_back(weights ? (*weights)[i] : 1.0f);
    }
  }
}

// One registration's shared state, filled stage by stage.
struct Registration {
  Registration(const data::RegistrationInput& input, const GeometricSettings& settings,
               RegistrationResult& result)
      : in(input), s(settings), res(result) {}
  const data::RegistrationInput& in;
  const GeometricSettings& s;
  RegistrationResult& res;
  Surface surf;
  double gy_surface = 0, gy_cloud = 0;  // ground heights (y, m) of the surface and of the cloud
  std::vector<solvers::BevPeak> peaks,
      reserve_peaks;                               // the search's candidates and the rescue's further peaks
  std::vector<Eigen::Vector2f> cloud_xz, surf_xz;  // the structure bands searched (x, z in m)
  std::vector<float> cloud_w, surf_w;              // their weights
  std::unique_ptr<solvers::PointIndex> index;
  std::unique_ptr<NormalCache> normals;
  std::vector<Eigen::Index> coarse, fine, screen;  // surface subsets: candidates, final refinement, screening
  double ty0 = 0;                                  // the starts' height: the two grounds coincide
  std::vector<IcpResult> refined;                  // every start's quick refinement
  size_t best = 0;                                 // the best of them by fitness
  std::vector<size_t> by_fitness;                  // refined's indices, best first
  geometry::Pose T_slid;                           // the best candidate after the slide search
  std::unique_ptr<ProjectiveTerms> projective;
  std::vector<geometry::Pose> finals;  // the starts screened in full first
  bool corridor_unsure = false;        // the corridor search moved the winner by a small gain

  void stage(const char* name, Clock::time_point t0) { res.stages.push_back({name, us_since(t0)}); }

  bool bands_searchable() const {
    return surf_xz.size() >= kMinBandPoints && cloud_xz.size() >= kMinBandPoints;
  }

  solvers::BevSearchSettings bev_settings() const {
    return {s.bev_size,        s.bev_cell_m,     s.yaw_step_deg,
            s.search_radius_m, s.bev_blur_cells, s.bev_highpass_cells};
  }

  // Global search over heading and ground-plane translation (bird's-eye-view correlation by FFT).
  void search() {
    gy_surface = ground_height_y(surf.points);
    gy_cloud = ground_height_y(in.cloud.xyz_m);
    mark_structure(surf, gy_surface, s.band_low_m);
    structure_band(in.cloud.xyz_m, nullptr, gy_cloud, s, cloud_xz, cloud_w);
    // Heights above each one's own ground; the prior's few per cent of scale error barely moves the band.
    structure_band(surf.points, &surf.weights, gy_surface, s, surf_xz, surf_w);
    if (!s.global_search || !bands_searchable()) return;
    const solvers::BevSearchSettings bev = bev_settings();
    const int count = s.candidates + std::max(0, s.rescue_peaks);
    peaks = s.search_scale_step > 0 ? solvers::bev_search_scaled(
                                          cloud_xz, cloud_w, surf_xz, surf_w, bev,
                                          {1.0, 1.0 - s.search_scale_step, 1.0 + s.search_scale_step}, count)
                                    : solvers::bev_search(cloud_xz, cloud_w, surf_xz, surf_w, bev, count);
    if (static_cast<int>(peaks.size()) > s.candidates) {
      reserve_peaks.assign(peaks.begin() + s.candidates, peaks.end());
      peaks.resize(static_cast<size_t>(s.candidates));
    }
  }

  // Each start's quick refinement (the initial guess, then the peaks), the best by fitness, and the slide
  // search: corridors (streets) let the ICP settle several metres along the camera's axis, where the walls
  // still fit; the projected occluding edges of the cloud (poles, trees, car ends) do not, so the shift along
  // the optical axis with the lowest edge chamfer is kept.
  void candidates() {
    coarse = even_subset(surf.points.cols(), s.candidate_points);
    ty0 = gy_surface - gy_cloud;  // X = R Y + t with R about y, so t_y = ground_cam - ground_cloud
    std::vector<geometry::Pose> starts;
    if (in.T_cam_cloud_init) starts.push_back(*in.T_cam_cloud_init);
    for (const auto& h : peaks) starts.push_back(peak_pose(h, ty0));
    for (const auto& T : starts)
      refined.push_back(
          refine(surf, coarse, *index, *normals, T, Eigen::VectorXd(), s.candidate_iterations, s));
    for (size_t i = 1; i < refined.size(); ++i)
      if (refined[i].fitness > refined[best].fitness) best = i;
    T_slid = refined[best].T_cam_cloud;
    if (s.edge_iterations > 0 || s.slide_search_m > 0) projective = std::make_unique<ProjectiveTerms>(in, s);
    if (s.slide_search_m > 0 && s.slide_step_m > 0) {
      projective->select(in.cloud.xyz_m, T_slid, /*with_depth=*/false);  // the chamfer reads the edges only
      double best_score = projective->chamfer(T_slid);
      const geometry::Pose T0 = T_slid;
      for (double d = -s.slide_search_m; d <= s.slide_search_m + 1e-9; d += s.slide_step_m) {
        const geometry::Pose Td = slid_along_axis(T0, d);
        const double sc = projective->chamfer(Td);
        if (sc < best_score - 1e-9) {
          best_score = sc;
          T_slid = Td;
        }
      }
    }
    fine = even_subset(surf.points.cols(), s.icp_points);
  }

  // The starts screened in full: the chosen candidate, its slide when the slide search moved it, and the next
  // distinct candidates by fitness (final_candidates; a street seen the other way round fits nearly as well).
  void choose_finals() {
    finals = {refined[best].T_cam_cloud};
    if (geometry::pose_error(T_slid, refined[best].T_cam_cloud).rte_m > 0.75) finals.push_back(T_slid);
    by_fitness.resize(refined.size());
    for (size_t i = 0; i < by_fitness.size(); ++i) by_fitness[i] = i;
    std::stable_sort(by_fitness.begin(), by_fitness.end(),
                     [&](size_t a, size_t b) { return refined[a].fitness > refined[b].fitness; });
    int extra = 0;
    for (size_t i : by_fitness) {
      if (extra + 1 >= s.final_candidates) break;
      if (near_any(refined[i].T_cam_cloud, finals, 2.0, 10.0)) continue;
      finals.push_back(refined[i].T_cam_cloud);
      ++extra;
    }
    screen = even_subset(surf.points.cols(), std::max(100, s.screen_points));
  }

  // Rescue (GeometricSettings::rescue_starts): when the prior disagrees with the winner, the truth is usually
  // among the starts not yet screened: a slide of the winner along the optical axis (a street lets the ICP
  // settle metres away), a turn of a few degrees, or the other candidates of the global search. Each is
  // quick-refined, then screened where the prior nearly agrees (rescue_quick_slack); one replaces the winner
  // only when the prior agrees with it clearly more (rescue_margin). Returns the starts it tried.
  std::vector<geometry::Pose> rescue(StartScreening& screening) {
    std::vector<geometry::Pose> extra_starts;
    auto is_new = [&](const geometry::Pose& T) {
      return !near_any(T, finals, 1.0, 5.0) && !near_any(T, extra_starts, 1.0, 5.0);
    };
    // Slides by -+rescue_slide_m, -+2 rescue_slide_m, -+4 rescue_slide_m, ... (rescue_slides in all): the ICP
    // from a slid start settles the heading first.
    const geometry::Pose T0 = screening.winner().T_cam_cloud;
    for (int k = 0; k < s.rescue_slides; ++k) {
      const double d = (k % 2 == 0 ? -1.0 : 1.0) * std::ldexp(s.rescue_slide_m, k / 2);
      if (const geometry::Pose Td = slid_along_axis(T0, d); is_new(Td)) extra_starts.push_back(Td);
    }
    // The winner turned by -+rescue_yaw_deg about the camera's centre (a facade seen head-on holds the ICP a
    // few degrees off in heading where the scale field tilts the wall back). Not filtered by is_new, whose
    // 5-degree tolerance would call them the winner.
    if (s.rescue_yaw_deg > 0)
      for (double sign : {-1.0, 1.0})
        extra_starts.push_back(turned_about_camera(T0, sign * s.rescue_yaw_deg));
    for (size_t i : by_fitness) {
      if (static_cast<int>(extra_starts.size()) >= s.rescue_starts) break;
      if (is_new(refined[i].T_cam_cloud)) extra_starts.push_back(refined[i].T_cam_cloud);
    }
    if (static_cast<int>(extra_starts.size()) > s.rescue_starts)
      extra_starts.resize(static_cast<size_t>(s.rescue_starts));
    // Each start first gets a candidate's quick refinement; only those the prior then agrees with nearly as
    // much as with the winner (within rescue_quick_slack) are screened in full.
    for (const auto& T : extra_starts) {
      if (s.rescue_quick_slack < 0) {
        screening.screen(T, false, s.rescue_margin);
        continue;
      }
      screening.quick_then_screen(T, screening.winner_agreement().share - s.rescue_quick_slack);
    }
    return extra_starts;
  }

  // Corridor search (GeometricSettings::corridor_*): where the prior agrees clearly more with the winner slid
  // along the optical axis than with the winner itself, the highest such slides are refined and screened.
  // Returns whether it moved the winner by less than corridor_confident_gain of agreement.
  bool corridor_search(StartScreening& screening) {
    const IcpResult w = screening.winner();  // a copy: a screening below may replace the winner
    const double share0 = screening.winner_agreement().share;
    const AxisProfile p = axis_profile(in, gy_cloud, w, s.corridor_step_m, s.corridor_step_m,
                                       s.axis_check_range_m, s.axis_check_points, s.corridor_projected, s);
    bool moved = false;
    for (double d : profile_maxima_above(p, s.corridor_gain, s.corridor_starts))
      moved |= screening.quick_then_screen(slid_along_axis(w.T_cam_cloud, d),
                                           screening.winner_agreement().share, s.corridor_margin);
    return moved && screening.winner_agreement().share < share0 + s.corridor_confident_gain;
  }

  // Further peaks as starts (the wider rescue's reserve_peaks, the scaled rescue's scaled_peaks): each
  // refined like a candidate, then the distinct ones screened where the prior nearly agrees. `tried`: the
  // starts tried so far, extended by the distinct refined peaks.
  void rescue_peaks(StartScreening& screening, const std::vector<solvers::BevPeak>& more_peaks,
                    std::vector<geometry::Pose>& tried) {
    for (const auto& h : more_peaks) {
      const IcpResult fit = refine(surf, coarse, *index, *normals, peak_pose(h, ty0), Eigen::VectorXd(),
                                   s.candidate_iterations, s);
      if (near_any(fit.T_cam_cloud, tried, 1.0, 5.0)) continue;
      tried.push_back(fit.T_cam_cloud);
      if (s.rescue_quick_slack >= 0 && fit_agreement(in, gy_cloud, fit, 2000, s).share <=
                                           screening.winner_agreement().share - s.rescue_quick_slack)
        continue;
      screening.screen(fit.T_cam_cloud, false, s.rescue_margin);
    }
  }

  // The global search again at the surface's scales 1 -+ rescue_scale_step (a prior whose metric scale is off
  // by a few per cent draws the road's edges too wide or too narrow, and the search's peaks come out turned):
  // the `candidates` strongest peaks of the two pooled.
  std::vector<solvers::BevPeak> scaled_peaks() const {
    if (!bands_searchable()) return {};
    return solvers::bev_search_scaled(cloud_xz, cloud_w, surf_xz, surf_w, bev_settings(),
                                      {1.0 - s.rescue_scale_step, 1.0 + s.rescue_scale_step}, s.candidates);
  }

  // A refined pose with the prior's agreement with it.
  struct Judged {
    IcpResult fit;
    PriorAgreement agree;
  };

  // Screening of the finals, the checks and rescues where the prior's agreement calls for them, the final
  // refinement with the projective terms, the axis climb and the verdict.
  void screen_and_finish() {
    StartScreening screening(
        ScreeningContext{in, gy_cloud, surf, *index, *normals, screen, coarse, refined[best].log_scale, s});
    const auto t0 = Clock::now();
    for (size_t i = 0; i < finals.size(); ++i) screening.screen(finals[i], i == 0, 0.0);
    stage("refine", t0);
    checks_and_rescues(screening);
    const size_t diagnostics_before = res.diagnostics.size();
    finish(screening, true);
    if (!res.confident && s.rescue_scale_step > 0 && s.global_search) {
      const auto t1 = Clock::now();
      if (scaled_rescue(screening)) {
        // The new winner's pose and verdict replace the first one's (and its diagnostics), judged by a
        // stricter flag: which pose the prior prefers depended on its scale, and the flag was not fitted on
        // such poses (at the plain flag, a tenth of those it passed on one held-out seed were wrong:
        // BENCHMARK.md, "The scaled rescue").
        res.diagnostics.resize(diagnostics_before);
        corridor_unsure = false;
        finish(screening, false, std::max(0.0, s.flag_rescued_margin));
        res.diagnostics.emplace_back(kDiagnosticScaleRescued, res.confident ? 2.0 : 1.0);
        if (res.confident && s.flag_rescued_margin < 0) {
          res.confident = false;
          res.reason = UncertainReason::kPriorDisagrees;
        }
      }
      stage("rescue_scaled", t1);
    }
  }

  // The final refinement of the screening's winner, the axis climb and the verdict (the flag at
  // `flag_margin`: confident where the failure score is below -flag_margin); `record` the stages' times.
  void finish(const StartScreening& screening, bool record, double flag_margin = 0) {
    auto t0 = Clock::now();
    const IcpResult& w = screening.winner();
    Judged final_pose{final_refine(w.T_cam_cloud, w.log_scale), {}};
    if (record && s.edge_iterations > 0) stage("edge_refine", t0);
    final_pose.agree = fit_agreement(in, gy_cloud, final_pose.fit, kFinalAgreementPoints, s);
    std::optional<Judged> left;  // the pose the climb left, when it moved
    if (s.axis_climb_m > 0) {
      t0 = Clock::now();
      left = axis_climb(final_pose);
      if (record) stage("axis_climb", t0);
    }
    judge(final_pose, left, screening, flag_margin);
  }

  // Scaled rescue (GeometricSettings::rescue_scale_step), where the verdict is not confident: the global
  // search's peaks at the surface's scales 1 -+ the step (scaled_peaks), refined and screened as the wider
  // rescue's. Returns whether one replaced the winner.
  bool scaled_rescue(StartScreening& screening) {
    const double before = screening.winner_agreement().share;
    std::vector<geometry::Pose> tried;
    for (const auto& [T, share] : screening.screened()) tried.push_back(T);
    rescue_peaks(screening, scaled_peaks(), tried);
    return screening.winner_agreement().share > before;
  }

  // The checks of the screened winner (turn, slide, corridor), then the rescues where the prior disagrees
  // with it.
  void checks_and_rescues(StartScreening& screening) {
    // Turn check (turn_check_vif): where the heading is weakly held apart from the scale field, the winner
    // turned by -+rescue_yaw_deg is screened even though the prior agrees with it.
    if (screening.winner().yaw_vif >= s.turn_check_vif &&
        screening.winner_agreement().share >= s.min_agreement && s.rescue_yaw_deg > 0) {
      const auto t0 = Clock::now();
      const geometry::Pose T0 = screening.winner().T_cam_cloud;
      for (double sign : {-1.0, 1.0})
        screening.screen(turned_about_camera(T0, sign * s.rescue_yaw_deg), false, s.turn_check_margin);
      stage("turn_check", t0);
    }
    // Slide check (slide_check_below): where the prior agrees, but not by much, the winner slid by
    // -+slide_check_m gets a quick refinement; one the prior agrees with more is screened in full.
    // The threshold is the winner's agreement at each try (the first slid start may have replaced it).
    if (const double share = screening.winner_agreement().share;
        share >= s.min_agreement && share < s.slide_check_below && s.slide_check_m > 0) {
      const auto t0 = Clock::now();
      const geometry::Pose T0 = screening.winner().T_cam_cloud;
      for (double sign : {-1.0, 1.0})
        screening.quick_then_screen(slid_along_axis(T0, sign * s.slide_check_m),
                                    screening.winner_agreement().share);
      stage("slide_check", t0);
    }
    if (s.corridor_starts > 0 && s.corridor_step_m > 0) {
      const auto t0 = Clock::now();
      corridor_unsure = corridor_search(screening);
      stage("corridor_search", t0);
    }
    if (s.rescue_starts > 0 && screening.winner_agreement().share < s.min_agreement) {
      auto t0 = Clock::now();
      const auto extra_starts = rescue(screening);
      stage("rescue", t0);
      if (screening.winner_agreement().share < s.min_agreement && !reserve_peaks.empty()) {
        t0 = Clock::now();
        std::vector<geometry::Pose> tried = finals;
        tried.insert(tried.end(), extra_starts.begin(), extra_starts.end());
        rescue_peaks(screening, reserve_peaks, tried);
        stage("rescue_peaks", t0);
      }
    }
  }

  // The final refinement from T: more points, with the projective terms.
  IcpResult final_refine(const geometry::Pose& T, const Eigen::VectorXd& log_scale) const {
    return refine(surf, fine, *index, *normals, T, log_scale, std::max(1, s.edge_iterations), s,
                  s.edge_iterations > 0 ? projective.get() : nullptr);
  }

  // Axis climb (GeometricSettings::axis_climb_m): where the prior agrees more with the final pose slid by
  // -+axis_climb_m along the optical axis, the final refinement runs again from that slide; its result
  // replaces `final_pose` if the prior agrees with it more. Returns the pose it left when it did.
  std::optional<Judged> axis_climb(Judged& final_pose) const {
    const std::vector<double> slides_m = {-s.axis_climb_m, s.axis_climb_m};
    const auto slid = fit_agreement_slid(in, gy_cloud, final_pose.fit, slides_m, kFinalAgreementPoints, s);
    const size_t up = slid[1].share > slid[0].share ? 1 : 0;  // the slide the prior agrees with more
    if (slid[up].share <= final_pose.agree.share) return std::nullopt;
    Judged climbed{
        final_refine(slid_along_axis(final_pose.fit.T_cam_cloud, slides_m[up]), final_pose.fit.log_scale),
        {}};
    climbed.agree = fit_agreement(in, gy_cloud, climbed.fit, kFinalAgreementPoints, s);
    if (climbed.agree.share <= final_pose.agree.share) return std::nullopt;
    std::swap(final_pose, climbed);
    return climbed;  // the pose it left
  }

  // The image check's measure (image_axis_gain) of pose T; nullopt where it cannot be taken.
  std::optional<double> image_measure(const geometry::Pose& T) const {
    if (!projective) return std::nullopt;
    return image_axis_gain(*projective, ImageEdgeMap(in.image, s.edge_truncate_px), in.cloud.xyz_m, T);
  }

  // The facing check's measure of fit (facing_agreement.hpp) on at most kFinalAgreementPoints visible points.
  FacingAgreement facing_of(const IcpResult& fit) const {
    return facing_agreement(in, gy_cloud, fit, *normals, kFinalAgreementPoints, s);
  }

  // The later checks' measures of the final pose: taken in full by record_measures where they are recorded,
  // else only where their checks run.
  struct CheckMeasures {
    std::optional<double> image_gain, self_similarity;
    std::optional<FacingAgreement> facing;
    std::optional<PriorCoverage> coverage;
  };

  CheckMeasures record_measures(const IcpResult& fit) {
    CheckMeasures m;
    if (!s.record_flag_features) return m;
    m.image_gain = image_measure(fit.T_cam_cloud);
    if (m.image_gain) res.diagnostics.emplace_back(kDiagnosticImageAxisGain, *m.image_gain);
    m.self_similarity = axis_self_similarity(in, gy_cloud, fit.T_cam_cloud, *index, *normals, s, 0.0);
    res.diagnostics.emplace_back(kDiagnosticAxisSelfSimilarity, *m.self_similarity);
    m.facing = facing_of(fit);
    res.diagnostics.insert(res.diagnostics.end(), {{kDiagnosticFacingShare, m.facing->share},
                                                   {kDiagnosticFacingTested, m.facing->tested},
                                                   {kDiagnosticFacingTerm, facing_term(*m.facing)}});
    m.coverage = prior_coverage(in, gy_cloud, fit, s);
    res.diagnostics.insert(res.diagnostics.end(), {{kDiagnosticCoverageShare, m.coverage->share},
                                                   {kDiagnosticCoverageTested, m.coverage->tested}});
    return m;
  }

  // Stage `name` on a pose still confident, where `on`: vetoes() true makes it not confident with `reason`
  // (and diagnostic `vetoed` 1 where one is named).
  template <class Vetoes>
  void check(const char* name, bool on, Vetoes&& vetoes, UncertainReason reason,
             const char* vetoed = nullptr) {
    if (!res.confident || !on) return;
    const auto t0 = Clock::now();
    if (vetoes()) {
      res.confident = false;
      res.reason = reason;
      if (vetoed) res.diagnostics.emplace_back(vetoed, 1.0);
    }
    stage(name, t0);
  }

  // The result: the final pose and the verdict (too few points tested, the flag, then the checks in order:
  // the axis check, the self-similarity check, the image check, the coverage check, the facing check). A
  // pose the climb reached is confident only if the pose it left passes the flag and the axis check too.
  void judge(const Judged& final_pose, const std::optional<Judged>& left, const StartScreening& screening,
             double flag_margin) {
    const IcpResult& fit = final_pose.fit;
    res.T_cam_cloud = fit.T_cam_cloud;
    res.fitness = fit.fitness;
    res.iterations = fit.iterations;
    const auto t0 = Clock::now();
    res.agreement = final_pose.agree.share;
    res.reason = UncertainReason::kNone;
    if (final_pose.agree.tested < s.min_agreement_points || final_pose.agree.share <= 0) {
      res.reason = UncertainReason::kTooFewPoints;
      return;
    }
    res.confident = flag_says_confident(in, gy_cloud, fit, final_pose.agree.share, screening.screened(), s,
                                        flag_margin, s.record_flag_features ? &res.diagnostics : nullptr);
    CheckMeasures m = record_measures(fit);
    if (res.confident && left) {
      res.confident = flag_says_confident(in, gy_cloud, left->fit, left->agree.share, screening.screened(), s,
                                          flag_margin);
      if (s.record_flag_features) res.diagnostics.emplace_back(kDiagnosticFlagLeftConfident, res.confident);
    }
    stage("flag", t0);
    if (!res.confident) {
      res.reason = UncertainReason::kPriorDisagrees;
      return;
    }
    // Ambiguity along the axis is the scene's: the pose the climb left is checked too.
    check(
        "axis_check", true,
        [&] {
          return corridor_unsure || ambiguous_along_axis(in, gy_cloud, fit, s) ||
                 (left && ambiguous_along_axis(in, gy_cloud, left->fit, s));
        },
        UncertainReason::kAmbiguousAlongAxis);
    // Counted in full or stopped early, the share reaches self_similar_share alike (self_similarity.hpp).
    check(
        "self_similarity", s.self_similar_share > 0,
        [&] {
          if (!m.self_similarity)
            m.self_similarity = axis_self_similarity(in, gy_cloud, fit.T_cam_cloud, *index, *normals, s,
                                                     s.self_similar_share);
          return *m.self_similarity >= s.self_similar_share;
        },
        UncertainReason::kAmbiguousAlongAxis);
    check(
        "image_check", s.image_check_gain > 0,
        [&] {
          if (!s.record_flag_features) m.image_gain = image_measure(fit.T_cam_cloud);
          return m.image_gain && *m.image_gain >= s.image_check_gain;
        },
        UncertainReason::kAmbiguousAlongAxis);
    check(
        "coverage_check", s.coverage_check_min > 0,
        [&] {
          if (!m.coverage) m.coverage = prior_coverage(in, gy_cloud, fit, s);
          return coverage_vetoes(*m.coverage, s.coverage_check_min);
        },
        UncertainReason::kPriorDisagrees, kDiagnosticCoverageVetoed);
    check(
        "facing_check", s.facing_check_min > 0,
        [&] {
          if (!m.facing) m.facing = facing_of(fit);
          return facing_term(*m.facing) < s.facing_check_min;
        },
        UncertainReason::kPriorDisagrees, kDiagnosticFacingVetoed);
  }
};

class GeometricEngine final : public SequentialEngine {
 public:
  explicit GeometricEngine(GeometricSettings s) : s_(s) {}
  std::string name() const override { return "geometric"; }

 private:
  RegistrationResult register_one(const data::RegistrationInput& in) const override {
    RegistrationResult res;
    res.T_cam_cloud = in.T_cam_cloud_init.value_or(geometry::Pose{});
    if (res.status = require_prior(in, name()); !res.status.ok()) return res;
    res.reason = UncertainReason::kTooFewPoints;  // until the pipeline gets far enough to judge
    if (in.cloud.size() < 100) return res;        // too little to register: not confident
    Registration r(in, s_, res);
    auto t0 = Clock::now();
    r.surf = lift(in, s_);
    r.stage("lift", t0);
    // The prior's measured pixel noise and whether it was smoothed, on every result that got this far.
    res.diagnostics.insert(res.diagnostics.end(), {{kDiagnosticPriorPixelNoise, r.surf.pixel_noise_log},
                                                   {kDiagnosticPriorSmoothed, r.surf.smoothed ? 1.0 : 0.0}});
    if (r.surf.points.cols() < 100) return res;
    t0 = Clock::now();
    r.search();
    r.stage("global_search", t0);
    if (r.peaks.empty() && !in.T_cam_cloud_init) return res;
    t0 = Clock::now();
    r.index = std::make_unique<solvers::PointIndex>(in.cloud.xyz_m);
    r.normals = std::make_unique<NormalCache>(*r.index, s_.normal_neighbours, s_.normal_min_ratio);
    r.stage("index", t0);
    t0 = Clock::now();
    r.candidates();
    r.stage("candidates", t0);
    r.choose_finals();
    r.screen_and_finish();
    return res;
  }

  GeometricSettings s_;
};

}  // namespace

std::unique_ptr<Engine> make_geometric_engine(const GeometricSettings& settings) {
  return std::make_unique<GeometricEngine>(settings);
}

}  // namespace i2p::engines
