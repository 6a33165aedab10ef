#include "i2p/data/depth_prior.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "i2p/common/named_enum.hpp"

namespace i2p::data {

Result<ConfidenceKind> parse_confidence_kind(const std::string& name) {
  // "unidepth" and "normalized": older names of the same two kinds.
  static constexpr std::array<EnumName<ConfidenceKind>, 4> kNames = {
      {{ConfidenceKind::kUniDepthUncertainty, "uncertainty"},
       {ConfidenceKind::kNormalizedConfidence, "confidence"},
       {ConfidenceKind::kUniDepthUncertainty, "unidepth"},
       {ConfidenceKind::kNormalizedConfidence, "normalized"}}};
  return parse_enum(name, kNames, "confidence kind");
}

namespace {
float percentile(std::vector<float> v, double q) {
  const size_t k = static_cast<size_t>(std::clamp(q, 0.0, 1.0) * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<long>(k), v.end());
  return v[k];
}
}  // namespace

GridF normalize_uncertainty(const GridF& uncertainty, const GridF& depth_m) {
  GridF out(uncertainty.width, uncertainty.height, 0.0f);
  std::vector<float> logs;
  logs.reserve(uncertainty.size());
  for (size_t i = 0; i < uncertainty.size(); ++i)
    if (depth_m.values[i] > 0) logs.push_back(std::log(uncertainty.values[i]));
  if (logs.empty()) return out;
  const float l05 = percentile(logs, 0.05);
  const float l95 = percentile(logs, 0.95);
  const float span = l95 - l05;
  for (size_t i = 0; i < uncertainty.size(); ++i) {
    if (!(depth_m.values[i] > 0)) continue;
    out.values[i] =
        span < 1e-6f ? 1.0f : std::clamp((l95 - std::log(uncertainty.values[i])) / span, 0.0f, 1.0f);
  }
  return out;
}

Result<DepthPrior> make_depth_prior(GridF depth_m, GridF confidence_raw, ConfidenceKind kind,
                                    const std::string& what) {
  if (depth_m.empty()) return invalid_argument(what + ".depth: the depth map is empty");
  if (!depth_m.same_size(confidence_raw))
    return invalid_argument(what + ".confidence: size " + std::to_string(confidence_raw.width) + "x" +
                            std::to_string(confidence_raw.height) + " differs from the depth map's " +
                            std::to_string(depth_m.width) + "x" + std::to_string(depth_m.height));
  for (size_t i = 0; i < depth_m.size(); ++i) {
    const float d = depth_m.values[i];
    if (!std::isfinite(d) || d < 0)
      return invalid_argument(what + ".depth: pixel (" + std::to_string(i % depth_m.width) + ", " +
                              std::to_string(i / depth_m.width) + ") is " +
                              (std::isfinite(d) ? "negative" : "not finite") + " (" + std::to_string(d) +
                              ")");
    const float c = confidence_raw.values[i];
    const bool ok = kind == ConfidenceKind::kUniDepthUncertainty ? (std::isfinite(c) && c > 0)
                                                                 : (std::isfinite(c) && c >= 0 && c <= 1);
    if (!ok)
      return invalid_argument(what + ".confidence: pixel (" + std::to_string(i % depth_m.width) + ", " +
                              std::to_string(i / depth_m.width) + ") is " + std::to_string(c) +
                              (kind == ConfidenceKind::kUniDepthUncertainty
                                   ? ", an uncertainty must be positive and finite"
                                   : ", a normalised confidence must lie in [0, 1]"));
  }
  size_t usable = 0;
  float lo = std::numeric_limits<float>::max(), hi = 0;
  for (const float d : depth_m.values)
    if (d > 0 && d <= kMaxPriorDepthM) {
      ++usable;
      lo = std::min(lo, d);
      hi = std::max(hi, d);
    }
  if (static_cast<double>(usable) < kMinPriorUsableFraction * static_cast<double>(depth_m.size()))
    return invalid_argument(what + ".depth: " + std::to_string(usable) + " of " +
                            std::to_string(depth_m.size()) + " pixels hold a usable depth in (0, " +
                            std::to_string(static_cast<int>(kMaxPriorDepthM)) + "] m; at least " +
                            std::to_string(static_cast<int>(kMinPriorUsableFraction * 100)) + " % must");
  if (hi - lo <= 1e-6f * hi)
    return invalid_argument(what + ".depth: every usable pixel holds the same depth (" + std::to_string(hi) +
                            " m); a map without structure cannot place the camera");
  DepthPrior prior;
  if (kind == ConfidenceKind::kUniDepthUncertainty) {
    prior.confidence = normalize_uncertainty(confidence_raw, depth_m);
  } else {
    prior.confidence = std::move(confidence_raw);
    for (size_t i = 0; i < depth_m.size(); ++i)
      if (!(depth_m.values[i] > 0)) prior.confidence.values[i] = 0;
  }
  prior.depth_m = std::move(depth_m);
  return prior;
}

Result<GridF> grid_from_npy(const NpyArray& array, const std::string& what) {
  const auto& s = array.shape;
  const bool ok =
      (s.size() == 2) || (s.size() == 3 && s[0] == 1) || (s.size() == 4 && s[0] == 1 && s[1] == 1);
  if (!ok || s.back() <= 0 || s[s.size() - 2] <= 0) {
    std::string shape;
    for (size_t i = 0; i < s.size(); ++i) shape += (i ? ", " : "") + std::to_string(s[i]);
    return invalid_argument(what + ": shape (" + shape + ") is not (H, W), (1, H, W) or (1, 1, H, W)");
  }
  GridF g;
  g.height = static_cast<int>(s[s.size() - 2]);
  g.width = static_cast<int>(s.back());
  g.values = array.values;
  return g;
}

Result<DepthPrior> load_depth_prior_npy(const std::filesystem::path& depth_npy,
                                        const std::filesystem::path& confidence_npy, ConfidenceKind kind) {
  auto d = read_npy(depth_npy);
  if (!d) return d.error();
  auto c = read_npy(confidence_npy);
  if (!c) return c.error();
  auto dg = grid_from_npy(*d, depth_npy.string());
  if (!dg) return dg.error();
  auto cg = grid_from_npy(*c, confidence_npy.string());
  if (!cg) return cg.error();
  return make_depth_prior(std::move(*dg), std::move(*cg), kind, depth_npy.stem().string());
}

Result<GridF> read_kitti_depth_png(const std::filesystem::path& path) {
  if (!std::filesystem::exists(path)) return not_found(path.string() + ": file not found");
  const cv::Mat m = cv::imread(path.string(), cv::IMREAD_ANYDEPTH | cv::IMREAD_GRAYSCALE);
  if (m.empty()) return invalid_argument(path.string() + ": not a decodable PNG");
  if (m.type() != CV_16UC1)
    return invalid_argument(path.string() + ": KITTI depth must be a 16-bit single-channel PNG");
  GridF g(m.cols, m.rows);
  for (int r = 0; r < m.rows; ++r)
    for (int c = 0; c < m.cols; ++c) g.at(c, r) = static_cast<float>(m.at<std::uint16_t>(r, c)) / 256.0f;
  return g;
}

GridF resize_nearest(const GridF& grid, int width, int height) {
  GridF out(width, height);
  const cv::Mat src(grid.height, grid.width, CV_32F, const_cast<float*>(grid.values.data()));
  cv::Mat dst(height, width, CV_32F, out.values.data());
  cv::resize(src, dst, cv::Size(width, height), 0, 0, cv::INTER_NEAREST_EXACT);
  return out;
}

GridF crop_grid(const GridF& grid, int x0, int y0, int width, int height) {
  GridF out(width, height);
  for (int r = 0; r < height; ++r) std::copy_n(&grid.at(x0, y0 + r), width, &out.at(0, r));
  return out;
}

DepthPrior resize_prior(const DepthPrior& prior, int width, int height) {
  return {resize_nearest(prior.depth_m, width, height), resize_nearest(prior.confidence, width, height),
          prior.simulated};
}

DepthPrior crop_prior(const DepthPrior& prior, int x0, int y0, int width, int height) {
  return {crop_grid(prior.depth_m, x0, y0, width, height), crop_grid(prior.confidence, x0, y0, width, height),
          prior.simulated};
}

}  // namespace i2p::data
