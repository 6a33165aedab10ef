#include "i2p/model/config.hpp"

#include <array>
#include <charconv>
#include <cmath>
#include <map>
#include <sstream>
#include <type_traits>

#include "i2p/common/named_enum.hpp"

namespace i2p::model {

namespace {

constexpr std::array<EnumName<RmdeVariant>, 6> kRmdeVariants{{
    {RmdeVariant::kNone, "none"},
    {RmdeVariant::kRawDepth, "raw-depth"},
    {RmdeVariant::kDepthRay, "depth-ray"},
    {RmdeVariant::kSurfacePoint, "surface-point"},
    {RmdeVariant::kUniformRays, "uniform-rays"},
    {RmdeVariant::kFull, "full"},
}};
constexpr std::array<EnumName<PruneSchedule>, 3> kPruneSchedules{{
    {PruneSchedule::kNone, "none"},
    {PruneSchedule::kEarly, "early"},
    {PruneSchedule::kAll, "all"},
}};

}  // namespace

const char* to_string(RmdeVariant v) { return enum_name(v, kRmdeVariants); }
const char* to_string(PruneSchedule p) { return enum_name(p, kPruneSchedules); }

Result<RmdeVariant> parse_rmde_variant(const std::string& s) {
  return parse_enum(s, kRmdeVariants, "RMDE variant");
}

Result<PruneSchedule> parse_prune_schedule(const std::string& s) {
  return parse_enum(s, kPruneSchedules, "pruning schedule");
}

ModelConfig ModelConfig::paper() { return {}; }

ModelConfig ModelConfig::small() {
  ModelConfig c;
  c.num_points = 8192;
  c.feature_dim = 32;
  c.stem_channels = 16;
  c.resnet_channels = {16, 32, 64, 64};
  c.resnet_blocks = {1, 1, 1, 1};
  c.point_grid_m = {0.6, 1.2, 2.4, 4.8};
  c.kpconv_channels = {16, 32, 64, 64};
  c.kpconv_blocks = {1, 1, 1, 1};
  c.max_neighbors = 16;
  c.max_level0_points = 6144;
  c.rmde_samples = 4;
  c.pe_frequencies = 4;
  c.num_queries = 32;
  c.gn_iterations = 5;
  c.batch = 4;
  c.epochs = 10;
  c.lr = 5e-4;
  return c;
}

Result<ModelConfig> ModelConfig::preset(const std::string& name) {
  if (name == "paper") return paper();
  if (name == "small") return small();
  return invalid_argument("preset: '" + name + "' is not one of paper, small");
}

namespace {

// Calls f(name, field) for every field, in a fixed order (the text format's order).
template <typename Config, typename F>
void visit_fields(Config& c, F&& f) {
  f("image_height", c.image_height);
  f("image_width", c.image_width);
  f("num_points", c.num_points);
  f("feature_dim", c.feature_dim);
  f("stem_channels", c.stem_channels);
  f("resnet_channels", c.resnet_channels);
  f("resnet_blocks", c.resnet_blocks);
  f("point_grid_m", c.point_grid_m);
  f("kpconv_channels", c.kpconv_channels);
  f("kpconv_blocks", c.kpconv_blocks);
  f("kernel_points", c.kernel_points);
  f("conv_radius", c.conv_radius);
  f("kernel_extent", c.kernel_extent);
  f("max_neighbors", c.max_neighbors);
  f("max_level0_points", c.max_level0_points);
  f("coarse_level", c.coarse_level);
  f("coarse_offset_scale_m", c.coarse_offset_scale_m);
  f("external_coarse", c.external_coarse);
  f("init_noise_ground_m", c.init_noise_ground_m);
  f("init_noise_height_m", c.init_noise_height_m);
  f("init_noise_yaw_deg", c.init_noise_yaw_deg);
  f("init_noise_tilt_deg", c.init_noise_tilt_deg);
  f("anchor_sigma_px", c.anchor_sigma_px);
  f("rmde", c.rmde);
  f("rmde_samples", c.rmde_samples);
  f("rmde_s_min_m", c.rmde_s_min_m);
  f("rmde_s_max_m", c.rmde_s_max_m);
  f("rmde_tau", c.rmde_tau);
  f("rmde_eps", c.rmde_eps);
  f("pe_frequencies", c.pe_frequencies);
  f("position_scale_m", c.position_scale_m);
  f("depth_scale_m", c.depth_scale_m);
  f("num_queries", c.num_queries);
  f("num_stages", c.num_stages);
  f("num_heads", c.num_heads);
  f("stage_level", c.stage_level);
  f("ffn_multiplier", c.ffn_multiplier);
  f("pvl", c.pvl);
  f("pvl_stages", c.pvl_stages);
  f("cqp", c.cqp);
  f("cqp_stages", c.cqp_stages);
  f("prune", c.prune);
  f("support_sigma_cells", c.support_sigma_cells);
  f("support_beta", c.support_beta);
  f("prune_tau", c.prune_tau);
  f("support_eps", c.support_eps);
  f("gn_iterations", c.gn_iterations);
  f("gn_damping", c.gn_damping);
  f("gn_min_depth_m", c.gn_min_depth_m);
  f("gn_huber_px", c.gn_huber_px);
  f("gn_prior_m", c.gn_prior_m);
  f("gn_prior_deg", c.gn_prior_deg);
  f("lambda_R", c.lambda_R);
  f("lambda_c", c.lambda_c);
  f("lambda_p", c.lambda_p);
  f("lambda_s", c.lambda_s);
  f("lambda_frustum", c.lambda_frustum);
  f("lambda_reproj", c.lambda_reproj);
  f("reproj_scale_px", c.reproj_scale_px);
  f("stage_weights", c.stage_weights);
  f("lr", c.lr);
  f("weight_decay", c.weight_decay);
  f("batch", c.batch);
  f("epochs", c.epochs);
  f("coarse_only_epochs", c.coarse_only_epochs);
}

std::string format_scalar(int v) { return std::to_string(v); }
std::string format_scalar(bool v) { return v ? "true" : "false"; }
std::string format_scalar(double v) {
  std::ostringstream s;
  s.precision(17);
  s << v;
  return s.str();
}
std::string format_scalar(RmdeVariant v) { return to_string(v); }
std::string format_scalar(PruneSchedule v) { return to_string(v); }
template <typename T, size_t N>
std::string format_scalar(const std::array<T, N>& a) {
  std::string out;
  for (size_t i = 0; i < N; ++i) out += (i ? ", " : "") + format_scalar(a[i]);
  return out;
}

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return {};
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

Status parse_scalar(const std::string& text, int& out) {
  const auto t = trim(text);
  auto [p, ec] = std::from_chars(t.data(), t.data() + t.size(), out);
  if (ec != std::errc{} || p != t.data() + t.size()) return invalid_argument("'" + t + "' is not an integer");
  return {};
}
Status parse_scalar(const std::string& text, double& out) {
  const auto t = trim(text);
  try {
    size_t used = 0;
    out = std::stod(t, &used);
    if (used != t.size() || !std::isfinite(out)) throw std::invalid_argument(t);
  } catch (const std::exception&) {
    return invalid_argument("'" + t + "' is not a finite number");
  }
  return {};
}
Status parse_scalar(const std::string& text, bool& out) {
  const auto t = trim(text);
  if (t == "true" || t == "1")
    out = true;
  else if (t == "false" || t == "0")
    out = false;
  else
    return invalid_argument("'" + t + "' is not true or false");
  return {};
}
Status parse_scalar(const std::string& text, RmdeVariant& out) {
  auto r = parse_rmde_variant(trim(text));
  if (!r) return r.error();
  out = *r;
  return {};
}
Status parse_scalar(const std::string& text, PruneSchedule& out) {
  auto r = parse_prune_schedule(trim(text));
  if (!r) return r.error();
  out = *r;
  return {};
}
template <typename T, size_t N>
Status parse_scalar(const std::string& text, std::array<T, N>& out) {
  std::stringstream in(text);
  std::string item;
  size_t i = 0;
  while (std::getline(in, item, ',')) {
    if (i >= N) return invalid_argument("more than " + std::to_string(N) + " values");
    if (auto st = parse_scalar(item, out[i++]); !st) return st;
  }
  if (i != N)
    return invalid_argument("expected " + std::to_string(N) + " comma-separated values, got " +
                            std::to_string(i));
  return {};
}

}  // namespace

Status ModelConfig::validate() const {
  auto bad = [](const std::string& m) { return Status(invalid_argument("model config: " + m)); };
  if (image_height < 32 || image_width < 32 || image_height % 32 || image_width % 32)
    return bad("image_height and image_width must be positive multiples of 32 (the backbone's stride)");
  if (num_points < 64) return bad("num_points must be >= 64");
  // num_heads first: the divisibility test below divides by it (found by fuzz_model_config).
  if (num_heads < 1) return bad("num_heads must be >= 1");
  if (feature_dim < 8 || feature_dim % num_heads)
    return bad("feature_dim must be >= 8 and divisible by num_heads");
  if (stem_channels < 1) return bad("stem_channels must be >= 1");
  for (int l = 0; l < kLevels; ++l) {
    if (resnet_channels[l] < 1 || resnet_blocks[l] < 1 || kpconv_channels[l] < 1 || kpconv_blocks[l] < 1)
      return bad("channels and block counts must be >= 1");
    if (!(point_grid_m[l] > 0) || (l > 0 && point_grid_m[l] <= point_grid_m[l - 1]))
      return bad("point_grid_m must be positive and increasing");
    if (!(rmde_s_min_m[l] > 0) || rmde_s_max_m[l] < rmde_s_min_m[l])
      return bad("need 0 < rmde_s_min_m <= rmde_s_max_m");
    if (!(rmde_tau[l] > 0)) return bad("rmde_tau must be positive");
  }
  if (kernel_points < 2 || max_neighbors < 1 || !(conv_radius > 0) || !(kernel_extent > 0))
    return bad("kernel_points >= 2, max_neighbors >= 1, conv_radius and kernel_extent > 0");
  if (max_level0_points < 16) return bad("max_level0_points must be >= 16");
  if (coarse_level < 0 || coarse_level >= kLevels) return bad("coarse_level must be in [0, 3]");
  if (rmde_samples < 1) return bad("rmde_samples must be >= 1");
  if (!(rmde_eps > 0) || !(position_scale_m > 0) || !(depth_scale_m > 0))
    return bad("eps and scales must be positive");
  if (pe_frequencies < 0 || pe_frequencies > 16) return bad("pe_frequencies must be in [0, 16]");
  if (num_queries < 4) return bad("num_queries must be >= 4 (PnP needs correspondences)");
  if (num_stages < 1 || num_stages > kMaxStages) return bad("num_stages must be in [1, 4]");
  for (int s = 0; s < num_stages; ++s) {
    if (stage_level[s] < 0 || stage_level[s] >= kLevels) return bad("stage_level must be in [0, 3]");
    if (!(support_sigma_cells[s] > 0) || support_beta[s] < 0 || prune_tau[s] < 0 || prune_tau[s] >= 1)
      return bad("support_sigma_cells > 0, support_beta >= 0, 0 <= prune_tau < 1");
    if (stage_weights[s] < 0) return bad("stage_weights must be >= 0");
  }
  if (ffn_multiplier < 1) return bad("ffn_multiplier must be >= 1");
  if (gn_iterations < 1 || gn_damping < 0 || !(gn_min_depth_m > 0) || !(gn_huber_px > 0))
    return bad("gn_iterations >= 1, gn_damping >= 0, gn_min_depth_m and gn_huber_px > 0");
  if (lambda_R < 0 || lambda_c < 0 || lambda_p < 0 || lambda_s < 0 || lambda_frustum < 0 || lambda_reproj < 0)
    return bad("loss weights must be >= 0");
  if (anchor_sigma_px < 0) return bad("anchor_sigma_px must be >= 0");
  if (gn_prior_m < 0 || gn_prior_deg < 0) return bad("gn_prior_m and gn_prior_deg must be >= 0");
  if (!(reproj_scale_px > 0)) return bad("reproj_scale_px must be > 0");
  if (init_noise_ground_m < 0 || init_noise_height_m < 0 || init_noise_yaw_deg < 0 || init_noise_tilt_deg < 0)
    return bad("init_noise_* must be >= 0");
  if (external_coarse && coarse_only_epochs > 0)
    return bad("coarse_only_epochs must be 0 with external_coarse (there is no coarse branch to train)");
  if (!(lr > 0) || weight_decay < 0 || batch < 1 || epochs < 0 || coarse_only_epochs < 0)
    return bad("lr > 0, weight_decay >= 0, batch >= 1, epochs >= 0, coarse_only_epochs >= 0");
  return {};
}

std::string ModelConfig::to_text() const {
  std::string out;
  visit_fields(*this, [&](const char* name, const auto& field) {
    out += std::string(name) + " = " + format_scalar(field) + "\n";
  });
  return out;
}

Result<ModelConfig> ModelConfig::parse(const std::string& text, const ModelConfig& base) {
  ModelConfig c = base;
  std::map<std::string, std::string> values;
  std::istringstream in(text);
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (auto hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    line = trim(line);
    if (line.empty()) continue;
    const auto eq = line.find('=');
    if (eq == std::string::npos)
      return invalid_argument("model config line " + std::to_string(line_no) + ": expected 'key = value'");
    values[trim(line.substr(0, eq))] = line.substr(eq + 1);
  }
  Status status;
  visit_fields(c, [&](const char* name, auto& field) {
    auto it = values.find(name);
    if (it == values.end() || !status) return;
    if (auto st = parse_scalar(it->second, field); !st)
      status = invalid_argument(std::string("model config: ") + name + ": " + st.error().message);
    values.erase(it);
  });
  if (!status) return status.error();
  if (!values.empty()) return invalid_argument("model config: unknown key '" + values.begin()->first + "'");
  if (auto st = c.validate(); !st) return st.error();
  return c;
}

}  // namespace i2p::model
