#include "i2p/data/prior_models.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "i2p/common/named_enum.hpp"
#include "i2p/data/random.hpp"

namespace i2p::data {

namespace {

constexpr float kMinUncertainty = 3.4e-4f, kMaxUncertainty = 2981.0f;  // UniDepthV2's range

// Per-pixel lognormal factor exp(N(0, sigma)) smoothed over a few pixels: the uncertainty's own error.
cv::Mat jitter(int w, int h, double sigma, Rng& rng) {
  cv::Mat n(h, w, CV_32F);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) n.at<float>(r, c) = static_cast<float>(rng.normal());
  cv::GaussianBlur(n, n, cv::Size(0, 0), 3.0);
  cv::Scalar mean, sd;
  cv::meanStdDev(n, mean, sd);
  cv::Mat out;
  cv::exp((n - mean[0]) * (sigma / std::max(sd[0], 1e-12)), out);
  return out;
}

SimulatedPrior finish(const cv::Mat& log_pred, cv::Mat uncertainty) {
  const int w = log_pred.cols, h = log_pred.rows;
  cv::min(cv::max(uncertainty, kMinUncertainty), kMaxUncertainty, uncertainty);
  SimulatedPrior out;
  out.prior.depth_m = GridF(w, h);
  out.uncertainty = GridF(w, h);
  cv::Mat depth(h, w, CV_32F, out.prior.depth_m.values.data());
  cv::exp(log_pred, depth);
  uncertainty.copyTo(cv::Mat(h, w, CV_32F, out.uncertainty.values.data()));
  out.prior.confidence = normalize_uncertainty(out.uncertainty, out.prior.depth_m);
  out.prior.simulated = true;
  return out;
}

// Depth where the truth has none (sky, or above a LiDAR's top beam): a network continues the surface below
// upwards, as the column's nearest known pixel beneath; a column with nothing known gets none_m.
GridF extended_upward(const GridF& truth, float none_m) {
  GridF out(truth.width, truth.height, none_m);
  for (int c = 0; c < truth.width; ++c) {
    float below = -1;
    for (int r = truth.height - 1; r >= 0; --r) {
      if (truth.at(c, r) > 0) below = truth.at(c, r);
      if (below > 0) out.at(c, r) = below;
    }
    if (below > 0)  // above the column's top known pixel: its depth
      for (int r = 0; r < truth.height && truth.at(c, r) <= 0; ++r) out.at(c, r) = below;
  }
  return out;
}

SimulatedPrior tilt_haze(const GridF& truth, PriorLevel level, std::uint64_t seed) {
  const double k = level == PriorLevel::kPoor ? 2.0 : 1.0;
  Rng rng(seed);
  const int w = truth.width, h = truth.height;
  const float sky_m = static_cast<float>(rng.uniform(60, 200));  // for columns where nothing is known
  const double g = rng.normal(0, 0.065 * k), tilt = rng.normal(0, 0.10 * k),
               compress = rng.uniform(0, 0.10 * k);
  const GridF filled = extended_upward(truth, sky_m);
  cv::Mat inv(h, w, CV_32F), known(h, w, CV_8U);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      known.at<uchar>(r, c) = truth.at(c, r) > 0 ? 1 : 0;
      inv.at<float>(r, c) = 1.0f / filled.at(c, r);
    }
  // Thin near structures (poles, posts) narrower than the kernel take the background: a grey opening of the
  // inverse depth, whose near things are its peaks. Then depth edges haloed: inverse depth blurred (a plane's
  // inverse depth is affine, so only edges and curved surfaces change).
  const int open_px = level == PriorLevel::kPoor ? 5 : 3;
  cv::Mat opened, halo;
  cv::morphologyEx(inv, opened, cv::MORPH_OPEN,
                   cv::getStructuringElement(cv::MORPH_RECT, cv::Size(open_px, open_px)));
  cv::GaussianBlur(opened, halo, cv::Size(0, 0), 1.5 * k);
  cv::Mat log_pred(h, w, CV_32F), unc(h, w, CV_32F);
  const float log_far = std::log(15.0f);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      float lp = -std::log(halo.at<float>(r, c));
      const float lost = std::abs(std::log(opened.at<float>(r, c) / inv.at<float>(r, c)));
      const float smear = std::abs(std::log(halo.at<float>(r, c) / opened.at<float>(r, c)));
      lp -= static_cast<float>(compress) * std::max(0.0f, lp - log_far);  // far range compressed
      const double noise_std = k * (0.010 + 0.0003 * std::min(std::exp(static_cast<double>(lp)), 80.0));
      const double ramp = tilt * (static_cast<double>(r) / h - 0.5);
      lp += static_cast<float>(g + ramp + rng.normal(0, noise_std));
      log_pred.at<float>(r, c) = lp;
      const float unknown = known.at<uchar>(r, c) ? 0.0f : 0.3f;  // continued upwards, no truth beneath
      // Half of the ramp: it senses that its ground is less sure away from the image's middle row.
      unc.at<float>(r, c) =
          lost + smear + static_cast<float>(noise_std + 0.5 * std::abs(ramp)) + unknown + 0.003f;
    }
  cv::Mat u = unc.mul(jitter(w, h, 0.5, rng)) * 10.0;
  return finish(log_pred, u);
}

SimulatedPrior lowres(const GridF& truth, PriorLevel level, std::uint64_t seed) {
  const double k = level == PriorLevel::kPoor ? 2.0 : 1.0;
  const int cell = level == PriorLevel::kPoor ? 16 : 8;
  Rng rng(seed);
  const int w = truth.width, h = truth.height;
  const int cw = std::max(2, (w + cell - 1) / cell), ch = std::max(2, (h + cell - 1) / cell);
  const float log_sky = static_cast<float>(std::log(100.0) + rng.normal(0, 0.2));
  const GridF filled = extended_upward(truth, std::exp(log_sky));
  cv::Mat logd(h, w, CV_32F);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) logd.at<float>(r, c) = std::log(filled.at(c, r));
  cv::Mat coarse, field_grid(3, 4, CV_32F), field;
  cv::resize(logd, coarse, cv::Size(cw, ch), 0, 0, cv::INTER_AREA);
  for (int r = 0; r < ch; ++r)
    for (int c = 0; c < cw; ++c)
      coarse.at<float>(r, c) += static_cast<float>(rng.normal(0, 0.012 * k));  // blocky noise
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) field_grid.at<float>(r, c) = static_cast<float>(rng.normal(0, 0.04 * k));
  cv::resize(field_grid, field, cv::Size(cw, ch), 0, 0, cv::INTER_CUBIC);
  cv::Mat up;
  cv::resize(coarse + field, up, cv::Size(w, h), 0, 0, cv::INTER_LINEAR);
  cv::Mat field_up;
  cv::resize(field, field_up, cv::Size(w, h), 0, 0, cv::INTER_LINEAR);
  const double g = rng.normal(0, 0.05 * k);
  cv::Mat log_pred = up + g;
  // What the network can see of its own error: the edges of its output and the far range.
  cv::Mat gx, gy, grad, far;
  cv::Sobel(up, gx, CV_32F, 1, 0, 3, 0.125);
  cv::Sobel(up, gy, CV_32F, 0, 1, 3, 0.125);
  cv::magnitude(gx, gy, grad);
  cv::exp(up, far);
  cv::Mat unc = grad * static_cast<float>(cell) + cv::min(far, 80.0f) * (0.02f / 80.0f) +
                0.5 * cv::abs(field_up) + 0.012 * k + 0.003;
  cv::Mat u = unc.mul(jitter(w, h, 0.4, rng)) * 10.0;
  return finish(log_pred, u);
}

// Errors of a network that is sure of the road and wrong about what stands on it, modelled apart from the
// other three: near objects fattened over their edges (a grey dilation of inverse depth), edge pixels mixed
// in depth (a blur of depth itself: "flying pixels" between the two sides), a depth-dependent scale (log
// depth stretched by a power about 10 m), a global scale, a roll (a ramp across the columns) and a bent
// ground (a quadratic down the rows), standing structure offset from the ground it stands on (weighted by how
// little its depth changes down the image), and noise correlated over a few pixels growing with depth. Its
// uncertainty is overconfident: it grows with depth and knows the noise level and half its mixed edge pixels,
// but none of the systematic terms nor the fattening.
SimulatedPrior dilated(const GridF& truth, PriorLevel level, std::uint64_t seed) {
  const double k = level == PriorLevel::kPoor ? 2.0 : 1.0;
  Rng rng(seed);
  const int w = truth.width, h = truth.height;
  const float sky_m = static_cast<float>(rng.uniform(50, 150));
  const double g = rng.normal(0, 0.055 * k), power = rng.normal(0, 0.03 * k), roll = rng.normal(0, 0.04 * k),
               bend = rng.normal(0, 0.12 * k), standing = rng.normal(0, 0.04 * k);
  const GridF filled = extended_upward(truth, sky_m);
  cv::Mat inv(h, w, CV_32F);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) inv.at<float>(r, c) = 1.0f / filled.at(c, r);
  const int grow_px = level == PriorLevel::kPoor ? 5 : 3;
  cv::Mat fat, depth, mixed;
  cv::dilate(inv, fat, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(grow_px, grow_px)));
  cv::divide(1.0, fat, depth);
  cv::GaussianBlur(depth, mixed, cv::Size(0, 0), 0.8 * k);
  cv::Mat logd;
  cv::log(mixed, logd);
  // Standing structure: where depth changes little down the image (a facade, a hedge, a trunk), unlike the
  // ground, whose log depth changes by d / (f h) per row (a camera h = 1.65 m above it, f about 0.58 of the
  // image's width in pixels as KITTI's; only a rough guide, as a network's own notion of "standing" is).
  const double ground_per_row = 1.0 / (0.58 * w * 1.65);
  cv::Mat dlog_dr;
  cv::Sobel(logd, dlog_dr, CV_32F, 0, 1, 3, 0.125);
  cv::Mat noise(h, w, CV_32F);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) noise.at<float>(r, c) = static_cast<float>(rng.normal());
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), 2.0);
  cv::Scalar mean, sd;
  cv::meanStdDev(noise, mean, sd);
  noise = (noise - mean[0]) / std::max(sd[0], 1e-12);
  const double log_ref = std::log(10.0);
  cv::Mat log_pred(h, w, CV_32F), unc(h, w, CV_32F);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      const double lt = logd.at<float>(r, c);
      const double d = std::min(std::exp(lt), 80.0);
      const double ground_ratio = std::abs(dlog_dr.at<float>(r, c)) / (ground_per_row * d);
      const double verticality = std::exp(-4.0 * ground_ratio * ground_ratio);
      const double row = static_cast<double>(r) / h - 0.5, col = static_cast<double>(c) / w - 0.5;
      const double noise_std = k * (0.008 + 0.0004 * d);
      const double lp = lt + power * (lt - log_ref) + g + roll * col + bend * row * row +
                        standing * verticality + noise_std * noise.at<float>(r, c) + rng.normal(0, 0.004 * k);
      log_pred.at<float>(r, c) = static_cast<float>(lp);
      const double mixing = std::abs(std::log(mixed.at<float>(r, c) / depth.at<float>(r, c)));
      unc.at<float>(r, c) = static_cast<float>(noise_std + 0.0002 * d + 0.5 * mixing + 0.002);
    }
  cv::Mat u = unc.mul(jitter(w, h, 0.3, rng)) * 10.0;
  return finish(log_pred, u);
}

}  // namespace

namespace {
constexpr std::array<EnumName<PriorModel>, 4> kPriorModelNames = {{{PriorModel::kLayered, "layered"},
                                                                   {PriorModel::kTiltHaze, "tilt-haze"},
                                                                   {PriorModel::kLowRes, "lowres"},
                                                                   {PriorModel::kDilated, "dilated"}}};
}  // namespace

Result<PriorModel> parse_prior_model(const std::string& name) {
  return parse_enum(name, kPriorModelNames, "prior model");
}

std::string prior_model_name(PriorModel model) { return enum_name(model, kPriorModelNames); }

std::vector<PriorModel> all_prior_models() {
  std::vector<PriorModel> models;
  for (const auto& e : kPriorModelNames) models.push_back(e.value);
  return models;
}

SimulatedPrior simulate_prior_model(PriorModel model, const GridF& truth, PriorLevel level,
                                    std::uint64_t seed) {
  switch (model) {
    case PriorModel::kTiltHaze:
      return tilt_haze(truth, level, seed);
    case PriorModel::kLowRes:
      return lowres(truth, level, seed);
    case PriorModel::kDilated:
      return dilated(truth, level, seed);
    case PriorModel::kLayered:
      break;
  }
  return simulate_prior(truth, SimulatedPriorSettings::for_level(level), seed);
}

}  // namespace i2p::data
