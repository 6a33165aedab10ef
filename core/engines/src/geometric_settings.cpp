// Named access to GeometricSettings' fields, for overrides from the command line (i2p-eval --set,
// i2p-server --geometric-setting) and for printing the effective configuration.
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>
#include <variant>
#include <vector>

#include "i2p/engines/geometric_engine.hpp"

namespace i2p::engines {

namespace {

using Field = std::variant<int GeometricSettings::*, float GeometricSettings::*, double GeometricSettings::*,
                           bool GeometricSettings::*>;

#define I2P_FIELD(name) \
  { #name, &GeometricSettings::name }
const std::vector<std::pair<std::string, Field>>& fields() {
  static const std::vector<std::pair<std::string, Field>> table = {
      I2P_FIELD(lift_stride_px),
      I2P_FIELD(min_confidence),
      I2P_FIELD(min_depth_m),
      I2P_FIELD(max_depth_m),
      I2P_FIELD(lift_smooth_px),
      I2P_FIELD(lift_smooth_log),
      I2P_FIELD(lift_smooth_above_noise),
      I2P_FIELD(scanner_top_margin_deg),
      I2P_FIELD(bev_cell_m),
      I2P_FIELD(bev_size),
      I2P_FIELD(yaw_step_deg),
      I2P_FIELD(search_radius_m),
      I2P_FIELD(band_low_m),
      I2P_FIELD(band_high_m),
      I2P_FIELD(bev_blur_cells),
      I2P_FIELD(bev_highpass_cells),
      I2P_FIELD(search_scale_step),
      I2P_FIELD(candidates),
      I2P_FIELD(slide_search_m),
      I2P_FIELD(slide_step_m),
      I2P_FIELD(final_candidates),
      I2P_FIELD(screen_points),
      I2P_FIELD(screen_iterations),
      I2P_FIELD(rescue_starts),
      I2P_FIELD(rescue_slides),
      I2P_FIELD(rescue_slide_m),
      I2P_FIELD(rescue_yaw_deg),
      I2P_FIELD(rescue_margin),
      I2P_FIELD(rescue_quick_slack),
      I2P_FIELD(rescue_peaks),
      I2P_FIELD(rescue_scale_step),
      I2P_FIELD(turn_check_vif),
      I2P_FIELD(turn_check_margin),
      I2P_FIELD(slide_check_below),
      I2P_FIELD(slide_check_m),
      I2P_FIELD(axis_climb_m),
      I2P_FIELD(corridor_starts),
      I2P_FIELD(corridor_step_m),
      I2P_FIELD(corridor_gain),
      I2P_FIELD(corridor_margin),
      I2P_FIELD(corridor_confident_gain),
      I2P_FIELD(corridor_projected),
      I2P_FIELD(global_search),
      I2P_FIELD(normal_neighbours),
      I2P_FIELD(normal_min_ratio),
      I2P_FIELD(candidate_iterations),
      I2P_FIELD(candidate_points),
      I2P_FIELD(icp_points),
      I2P_FIELD(icp_gate_start_m),
      I2P_FIELD(icp_gate_end_m),
      I2P_FIELD(prior_sigma_rel),
      I2P_FIELD(prior_sigma0_m),
      I2P_FIELD(huber_sigma),
      I2P_FIELD(gate_sigma),
      I2P_FIELD(estimate_scale),
      I2P_FIELD(smooth_scale),
      I2P_FIELD(scale_grid_cols),
      I2P_FIELD(scale_grid_rows),
      I2P_FIELD(scale_field_log_std),
      I2P_FIELD(scale_hold_vif),
      I2P_FIELD(scale_hold_log_std),
      I2P_FIELD(edge_iterations),
      I2P_FIELD(depth_term_weight),
      I2P_FIELD(depth_term_max_gradient),
      I2P_FIELD(depth_term_points),
      I2P_FIELD(depth_term_window_px),
      I2P_FIELD(edge_log_gradient),
      I2P_FIELD(edge_truncate_px),
      I2P_FIELD(edge_sigma_px),
      I2P_FIELD(edge_huber_px),
      I2P_FIELD(edge_weight),
      I2P_FIELD(edge_scanner_origin),
      I2P_FIELD(min_scale),
      I2P_FIELD(max_scale),
      I2P_FIELD(inlier_m),
      I2P_FIELD(min_agreement),
      I2P_FIELD(agreement_uses_field),
      I2P_FIELD(min_agreement_points),
      I2P_FIELD(flag_min_agreement),
      I2P_FIELD(flag_bias),
      I2P_FIELD(flag_w_agreement),
      I2P_FIELD(flag_w_turned),
      I2P_FIELD(flag_w_slid),
      I2P_FIELD(flag_w_rival),
      I2P_FIELD(flag_w_fitness),
      I2P_FIELD(flag_w_log_yaw_vif),
      I2P_FIELD(flag_w_slid_excess),
      I2P_FIELD(flag_slid_knot),
      I2P_FIELD(flag_rescued_margin),
      I2P_FIELD(flag_turn_deg),
      I2P_FIELD(flag_slide_m),
      I2P_FIELD(axis_check_min_m),
      I2P_FIELD(axis_check_step_m),
      I2P_FIELD(axis_check_range_m),
      I2P_FIELD(axis_check_margin),
      I2P_FIELD(axis_check_points),
      I2P_FIELD(axis_check_projected),
      I2P_FIELD(self_similar_share),
      I2P_FIELD(self_similar_tolerance_m),
      I2P_FIELD(self_similar_points),
      I2P_FIELD(image_check_gain),
      I2P_FIELD(facing_check_min),
      I2P_FIELD(coverage_check_min),
      I2P_FIELD(record_flag_features),
  };
  return table;
}
#undef I2P_FIELD

template <typename T>
bool parse_number(const std::string& text, T& out) {
  std::istringstream in(text);
  in >> out;
  return !in.fail() && (in >> std::ws).eof();
}

}  // namespace

Status set_geometric_setting(GeometricSettings& s, const std::string& key, const std::string& value) {
  for (const auto& [name, field] : fields()) {
    if (name != key) continue;
    bool ok = std::visit(
        [&](auto member) {
          using T = std::remove_reference_t<decltype(s.*member)>;
          if constexpr (std::is_same_v<T, bool>) {
            if (value == "true" || value == "1") return (s.*member = true), true;
            if (value == "false" || value == "0") return (s.*member = false), true;
            return false;
          } else {
            return parse_number(value, s.*member);
          }
        },
        field);
    if (!ok) return invalid_argument("geometric setting '" + key + "': '" + value + "' is not a valid value");
    return {};
  }
  std::string known;
  for (const auto& f : fields()) known += (known.empty() ? "" : ", ") + f.first;
  return invalid_argument("geometric setting '" + key + "' is unknown (known: " + known + ")");
}

Result<GeometricSettings> parse_geometric_settings(const std::vector<std::string>& overrides) {
  GeometricSettings gs;
  for (const auto& kv : overrides) {
    const auto eq = kv.find('=');
    if (eq == std::string::npos || eq == 0)
      return invalid_argument("engine setting '" + kv + "' is not of the form key=value");
    if (Status st = set_geometric_setting(gs, kv.substr(0, eq), kv.substr(eq + 1)); !st.ok())
      return st.error();
  }
  return gs;
}

std::string geometric_settings_text(const GeometricSettings& s) {
  std::ostringstream out;
  out.precision(12);  // enough to read a fitted weight back unchanged
  for (const auto& [name, field] : fields()) {
    out << name << " = ";
    std::visit(
        [&](auto member) {
          if constexpr (std::is_same_v<std::remove_cvref_t<decltype(s.*member)>, bool>)
            out << (s.*member ? "true" : "false");
          else
            out << s.*member;
        },
        field);
    out << '\n';
  }
  return out.str();
}

}  // namespace i2p::engines
