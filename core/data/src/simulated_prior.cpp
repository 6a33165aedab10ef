#include "i2p/data/simulated_prior.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "i2p/common/named_enum.hpp"
#include "i2p/data/random.hpp"

namespace i2p::data {

Result<PriorLevel> parse_prior_level(const std::string& name) {
  static constexpr std::array<EnumName<PriorLevel>, 2> kNames = {
      {{PriorLevel::kDefault, "default"}, {PriorLevel::kPoor, "poor"}}};
  return parse_enum(name, kNames, "prior level");
}

SimulatedPriorSettings SimulatedPriorSettings::for_level(PriorLevel level) {
  SimulatedPriorSettings s;
  if (level == PriorLevel::kPoor) {
    // Slightly more than 2: exp() and the floor of error that the true depth itself carries (LiDAR
    // densification) make AbsRel grow a little less than linearly in the error terms. Measured: x2.0 AbsRel.
    constexpr double k = 2.1;
    s.global_scale_log_std *= k;
    s.lowfreq_log_std *= k;
    s.noise_log_std_base *= k;
    s.noise_log_std_per_m *= k;
    s.blob_log_bias *= k;
    s.edge_band_px *= 2;
    s.unknown_log_std *= k;
  }
  return s;
}

namespace {

cv::Mat as_mat(GridF& g) { return cv::Mat(g.height, g.width, CV_32F, g.values.data()); }

// Unit-variance Gaussian noise blurred to a correlation length of sigma_px, renormalised to unit std.
cv::Mat correlated_noise(int w, int h, double sigma_px, Rng& rng) {
  cv::Mat n(h, w, CV_32F);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) n.at<float>(r, c) = static_cast<float>(rng.normal());
  if (sigma_px > 0) cv::GaussianBlur(n, n, cv::Size(0, 0), sigma_px);
  cv::Scalar mean, stddev;
  cv::meanStdDev(n, mean, stddev);
  n = (n - mean[0]) / std::max(stddev[0], 1e-12);
  return n;
}

// Sum of random 2D cosines with 0.3..2 cycles per image, normalised to zero mean and std `stddev`.
cv::Mat lowfreq_field(int w, int h, double stddev, Rng& rng) {
  cv::Mat f = cv::Mat::zeros(h, w, CV_32F);
  std::vector<float> cu(static_cast<size_t>(w)), su(static_cast<size_t>(w));
  for (int k = 0; k < 6; ++k) {
    const double amp = rng.normal();
    const double ku = (rng.uniform() < 0.5 ? -1 : 1) * rng.uniform(0.3, 2.0) * 2 * M_PI / w;
    const double kv = rng.uniform(0.3, 2.0) * 2 * M_PI / h;
    const double phase = rng.uniform(0, 2 * M_PI);
    for (int c = 0; c < w; ++c) {
      cu[static_cast<size_t>(c)] = static_cast<float>(std::cos(ku * c + phase));
      su[static_cast<size_t>(c)] = static_cast<float>(std::sin(ku * c + phase));
    }
    for (int r = 0; r < h; ++r) {
      const auto cv_ = static_cast<float>(amp * std::cos(kv * r)),
                 sv = static_cast<float>(amp * std::sin(kv * r));
      float* row = f.ptr<float>(r);
      for (int c = 0; c < w; ++c)
        row[c] += cu[static_cast<size_t>(c)] * cv_ - su[static_cast<size_t>(c)] * sv;
    }
  }
  cv::Scalar mean, sd;
  cv::meanStdDev(f, mean, sd);
  return (f - mean[0]) * (stddev / std::max(sd[0], 1e-12));
}

// Fills pixels without true depth: upward from the topmost known pixel of each column, then any remaining
// hole from its nearest known neighbour along the row. Returns the filled log depth.
cv::Mat filled_log_depth(const GridF& depth, const cv::Mat& known) {
  const int w = depth.width, h = depth.height;
  cv::Mat logd(h, w, CV_32F, cv::Scalar(std::log(80.0f)));
  std::vector<char> col_has(static_cast<size_t>(w), 0);
  for (int c = 0; c < w; ++c) {
    float below = -1;
    for (int r = h - 1; r >= 0; --r) {  // bottom-up: holes take the value below them, the top region too
      if (known.at<uchar>(r, c)) {
        below = std::log(depth.at(c, r));
        col_has[static_cast<size_t>(c)] = 1;
      }
      if (below > -1) logd.at<float>(r, c) = known.at<uchar>(r, c) ? std::log(depth.at(c, r)) : below;
    }
  }
  // Columns without any known pixel copy the nearest column on their left that has one (or the first one).
  const auto first = std::find(col_has.begin(), col_has.end(), 1);
  if (first == col_has.end()) return logd;  // nothing known: a constant 80 m
  int source = static_cast<int>(first - col_has.begin());
  for (int c = 0; c < w; ++c) {
    if (col_has[static_cast<size_t>(c)])
      source = c;
    else
      logd.col(source).copyTo(logd.col(c));
  }
  return logd;
}

}  // namespace

SimulatedPrior simulate_prior(const GridF& true_depth_m, const SimulatedPriorSettings& s,
                              std::uint64_t seed) {
  const int w = true_depth_m.width, h = true_depth_m.height;
  Rng rng(seed);
  cv::Mat known(h, w, CV_8U);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) known.at<uchar>(r, c) = true_depth_m.at(c, r) > 0 ? 1 : 0;
  const cv::Mat logd = filled_log_depth(true_depth_m, known);

  // g, l, n (see header).
  const double g = rng.normal(0.0, s.global_scale_log_std);
  const cv::Mat l = lowfreq_field(w, h, s.lowfreq_log_std, rng);
  const cv::Mat n_unit = correlated_noise(w, h, s.noise_correlation_px, rng);
  cv::Mat sigma_n(h, w, CV_32F);
  cv::Mat depth_filled;
  cv::exp(logd, depth_filled);
  // Noise grows with depth up to 80 m (beyond, a network's depth saturates rather than diverges).
  sigma_n = s.noise_log_std_base + s.noise_log_std_per_m * cv::min(depth_filled, 80.0);

  // b: elliptic blobs with a smooth (Gaussian) profile.
  cv::Mat b = cv::Mat::zeros(h, w, CV_32F);
  const int blobs = static_cast<int>(rng.index(static_cast<std::uint64_t>(2 * s.blob_count + 1)));
  for (int k = 0; k < blobs; ++k) {
    const double u0 = rng.uniform(0, w), v0 = rng.uniform(h * 0.3, h);
    const double ru = rng.uniform(10, 60), rv = rng.uniform(5, 30);
    const double bias = (rng.uniform() < 0.5 ? -1 : 1) * s.blob_log_bias * rng.uniform(0.5, 1.5);
    for (int r = std::max(0, static_cast<int>(v0 - 3 * rv)); r < std::min(h, static_cast<int>(v0 + 3 * rv));
         ++r)
      for (int c = std::max(0, static_cast<int>(u0 - 3 * ru)); c < std::min(w, static_cast<int>(u0 + 3 * ru));
           ++c) {
        const double q = ((c - u0) / ru) * ((c - u0) / ru) + ((r - v0) / rv) * ((r - v0) / rv);
        b.at<float>(r, c) += static_cast<float>(bias * std::exp(-0.5 * q));
      }
  }

  // Unknown region: an extra smooth error.
  cv::Mat unknown;
  cv::compare(known, 0, unknown, cv::CMP_EQ);  // 255 where unknown
  cv::Mat unknown_f;
  unknown.convertTo(unknown_f, CV_32F, 1.0 / 255);
  const cv::Mat u_err = correlated_noise(w, h, 20.0, rng) * s.unknown_log_std;

  cv::Mat pred_log = logd + g + l + n_unit.mul(sigma_n) + b + u_err.mul(unknown_f);

  // Edge smearing: blur linear depth across discontinuities of the true depth, within the band.
  cv::Mat gx, gy, jump;
  cv::Sobel(logd, gx, CV_32F, 1, 0, 3, 0.125);
  cv::Sobel(logd, gy, CV_32F, 0, 1, 3, 0.125);
  cv::magnitude(gx, gy, jump);
  cv::Mat edges = jump > s.edge_log_jump * 0.5;
  cv::Mat band;
  const int k = 2 * static_cast<int>(std::ceil(s.edge_band_px)) + 1;
  cv::dilate(edges, band, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(k, k)));
  cv::Mat pred_lin, blurred;
  cv::exp(pred_log, pred_lin);
  cv::GaussianBlur(pred_lin, blurred, cv::Size(0, 0), std::max(1.0, s.edge_band_px));
  blurred.copyTo(pred_lin, band);
  cv::Mat band_f;
  band.convertTo(band_f, CV_32F, 1.0 / 255);

  // Uncertainty: what the network could know of its local error (not g), with a lognormal jitter.
  cv::Mat edge_err = band_f * static_cast<float>(s.edge_log_jump);
  cv::Mat local = cv::abs(l) + sigma_n + cv::abs(b) + edge_err +
                  unknown_f * static_cast<float>(s.unknown_log_std) + 0.002;
  cv::Mat jitter;
  cv::exp(correlated_noise(w, h, 4.0, rng) * s.uncertainty_jitter_log_std, jitter);
  cv::Mat unc = local.mul(jitter) * 10.0;  // scale is irrelevant to Norm; keeps values in UniDepthV2's range
  cv::min(cv::max(unc, 3.4e-4), 2981.0, unc);

  SimulatedPrior out;
  out.prior.depth_m = GridF(w, h);
  out.uncertainty = GridF(w, h);
  pred_lin.copyTo(as_mat(out.prior.depth_m));
  unc.copyTo(as_mat(out.uncertainty));
  out.prior.confidence = normalize_uncertainty(out.uncertainty, out.prior.depth_m);
  out.prior.simulated = true;
  return out;
}

GridF sparse_lidar_depth(const PointCloud& cloud_cam, const geometry::PinholeCamera& camera) {
  GridF d(camera.width, camera.height, 0.0f);
  const auto proj = geometry::project_points(camera, cloud_cam.xyz_m, 0.1);
  for (Eigen::Index i = 0; i < cloud_cam.size(); ++i) {
    if (!proj.valid[static_cast<size_t>(i)]) continue;
    const int c = static_cast<int>(std::lround(proj.uv(0, i))),
              r = static_cast<int>(std::lround(proj.uv(1, i)));
    float& px = d.at(std::clamp(c, 0, d.width - 1), std::clamp(r, 0, d.height - 1));
    const float z = proj.depth_m[i];
    if (px == 0 || z < px) px = z;
  }
  return d;
}

int median_gap_px(const GridF& d, bool vertical) {
  std::vector<int> gaps;
  const int outer = vertical ? d.width : d.height, inner = vertical ? d.height : d.width;
  for (int o = 0; o < outer; o += vertical ? 3 : 2) {
    int last = -1;
    for (int i = 0; i < inner; ++i) {
      if ((vertical ? d.at(o, i) : d.at(i, o)) <= 0) continue;
      if (last >= 0 && i - last > 1) gaps.push_back(i - last);
      last = i;
    }
  }
  if (gaps.size() < 50) return 0;
  std::nth_element(gaps.begin(), gaps.begin() + static_cast<long>(gaps.size() / 2), gaps.end());
  return gaps[gaps.size() / 2];
}

namespace {

// Fills the gaps of at most max_gap px between two measured pixels of a line (a row or a column) that lie on
// one surface, linearly in inverse depth: exact on a plane, whose inverse depth is affine in the image
// coordinates. One surface: depths within kSameSurface of each other, or a straight continuation of the
// neighbouring gap's inverse-depth slope (the ground seen at a grazing angle, where consecutive beams differ
// by 20-40 % in depth). Gaps across a depth edge stay empty for the morphological fill.
void interpolate_lines(GridF& d, bool vertical, int max_gap) {
  constexpr float kSameSurface = 0.12f;  // |d1 - d0| / min(d0, d1)
  constexpr float kOnTheLine = 0.1f;     // |w_predicted - w| / w for a straight continuation
  const int outer = vertical ? d.width : d.height, inner = vertical ? d.height : d.width;
  auto at = [&](int o, int i) -> float& { return vertical ? d.at(o, i) : d.at(i, o); };
  std::vector<int> idx;
  std::vector<float> w;
  for (int o = 0; o < outer; ++o) {
    idx.clear();
    w.clear();
    for (int i = 0; i < inner; ++i)
      if (at(o, i) > 0) {
        idx.push_back(i);
        w.push_back(1.0f / at(o, i));
      }
    // Whether sample k, extrapolated along the segment (j, k), predicts sample m's inverse depth.
    auto predicts = [&](size_t j, size_t k, size_t m) {
      const float slope = (w[k] - w[j]) / static_cast<float>(idx[k] - idx[j]);
      const float pred = w[k] + slope * static_cast<float>(idx[m] - idx[k]);
      return std::abs(pred - w[m]) <= kOnTheLine * w[m];
    };
    for (size_t k = 0; k + 1 < idx.size(); ++k) {
      const int gap = idx[k + 1] - idx[k];
      if (gap <= 1 || gap > max_gap) continue;
      const float z0 = 1.0f / w[k], z1 = 1.0f / w[k + 1];
      const bool same = std::abs(z1 - z0) <= kSameSurface * std::min(z0, z1) ||
                        (k > 0 && idx[k] - idx[k - 1] > 1 && predicts(k - 1, k, k + 1)) ||
                        (k + 2 < idx.size() && idx[k + 2] - idx[k + 1] > 1 && predicts(k + 2, k + 1, k));
      if (!same) continue;
      for (int i = idx[k] + 1; i < idx[k + 1]; ++i) {
        const float t = static_cast<float>(i - idx[k]) / static_cast<float>(gap);
        at(o, i) = 1.0f / (w[k] + t * (w[k + 1] - w[k]));
      }
    }
  }
}

}  // namespace

GridF densify_depth(const GridF& sparse_in) {
  constexpr float kMax = 200.0f;  // depth is inverted as kMax - d so that max-filters prefer near points
  GridF sparse = sparse_in;
  const int gap_v = median_gap_px(sparse, true);
  const bool sparse_scan = gap_v > kSparseRowGapPx;
  if (sparse_scan) {
    const int gap_h = std::max(2, median_gap_px(sparse, false));
    interpolate_lines(sparse, false, 3 * gap_h);  // along each beam's row first, then between the rows
    interpolate_lines(sparse, true, 2 * gap_v);
  }
  GridF work = sparse;
  cv::Mat inv = as_mat(work);
  for (float& v : work.values) v = v > 0.1f ? kMax - std::min(v, kMax - 1.0f) : 0.0f;
  if (!sparse_scan) {  // a dense scan's neighbouring returns are joined; an interpolated one is already
                       // joined
    const cv::Mat diamond =
        (cv::Mat_<uchar>(5, 5) << 0, 0, 1, 0, 0, 0, 1, 1, 1, 0, 1, 1, 1, 1, 1, 0, 1, 1, 1, 0, 0, 0, 1, 0, 0);
    cv::dilate(inv, inv, diamond);
    cv::morphologyEx(inv, inv, cv::MORPH_CLOSE, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(5, 5)));
  }
  // Holes left (edges, gaps too wide) take the nearest surface around them, in growing windows.
  std::vector<int> windows = {7, 15, 31};
  if (sparse_scan) windows.push_back(2 * gap_v + 1);
  for (int ksize : windows) {
    cv::Mat dil;
    cv::dilate(inv, dil, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(ksize, ksize)));
    cv::Mat empty = inv < 0.1f;
    dil.copyTo(inv, empty);
  }
  if (!sparse_scan) cv::medianBlur(inv, inv, 5);
  // Above the top LiDAR return of each column there is no measurement: leave it unknown.
  GridF out(sparse.width, sparse.height, 0.0f);
  for (int c = 0; c < sparse.width; ++c) {
    int top = sparse.height;
    for (int r = 0; r < sparse.height; ++r)
      if (sparse.at(c, r) > 0) {
        top = r;
        break;
      }
    for (int r = top; r < sparse.height; ++r) {
      const float v = inv.at<float>(r, c);
      out.at(c, r) = v > 0.1f ? kMax - v : 0.0f;
    }
  }
  return out;
}

SimulatedPrior simulate_prior_from_lidar(const PointCloud& cloud_cam, const geometry::PinholeCamera& camera,
                                         const SimulatedPriorSettings& settings, std::uint64_t seed) {
  return simulate_prior(densify_depth(sparse_lidar_depth(cloud_cam, camera)), settings, seed);
}

double abs_rel(const GridF& pred, const GridF& truth) {
  double sum = 0;
  size_t n = 0;
  for (size_t i = 0; i < truth.size(); ++i) {
    if (truth.values[i] > 0 && pred.values[i] > 0) {
      sum += std::abs(pred.values[i] - truth.values[i]) / truth.values[i];
      ++n;
    }
  }
  return n ? sum / static_cast<double>(n) : 0.0;
}

}  // namespace i2p::data
