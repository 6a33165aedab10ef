// Statistics of the simulated prior against a true depth, and the checks the foundation issue sets on them:
// default AbsRel in [0.05, 0.07], per-image scale error std >= 3 %, `poor` doubles AbsRel, and the
// uncertainty tracks the local error.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <string>
#include <vector>

#include "i2p/data/prior_models.hpp"
#include "i2p/data/simulated_prior.hpp"

namespace i2p::test {

using data::GridF;
using data::PriorLevel;

inline double spearman(std::vector<double> a, std::vector<double> b) {
  auto ranks = [](const std::vector<double>& v) {
    std::vector<size_t> idx(v.size());
    std::iota(idx.begin(), idx.end(), 0);
    std::sort(idx.begin(), idx.end(), [&](size_t i, size_t j) { return v[i] < v[j]; });
    std::vector<double> r(v.size());
    for (size_t k = 0; k < idx.size(); ++k) r[idx[k]] = static_cast<double>(k);
    return r;
  };
  const auto ra = ranks(a), rb = ranks(b);
  const double n = static_cast<double>(a.size()), mean = (n - 1) / 2;
  double num = 0, da = 0, db = 0;
  for (size_t i = 0; i < ra.size(); ++i) {
    num += (ra[i] - mean) * (rb[i] - mean);
    da += (ra[i] - mean) * (ra[i] - mean);
    db += (rb[i] - mean) * (rb[i] - mean);
  }
  return num / std::sqrt(da * db);
}

struct PriorStats {
  double abs_rel = 0;                // mean over images
  double log_scale_std = 0;          // std over images of median(log(pred / true))
  double uncertainty_rank_corr = 0;  // mean over images of Spearman(uncertainty, |log error - median|)
};

// `truths` are the true depths to compare with; `inputs` what the simulator starts from.
inline PriorStats measure_prior(const std::vector<GridF>& inputs, const std::vector<GridF>& truths,
                                PriorLevel level, data::PriorModel model = data::PriorModel::kLayered) {
  PriorStats s;
  std::vector<double> scales;
  for (size_t i = 0; i < inputs.size(); ++i) {
    const auto sim = data::simulate_prior_model(model, inputs[i], level, 1000 + i);
    s.abs_rel += data::abs_rel(sim.prior.depth_m, truths[i]);
    std::vector<double> logerr, unc;
    for (size_t k = 0; k < truths[i].size(); k += 3)
      if (truths[i].values[k] > 0) {
        logerr.push_back(std::log(sim.prior.depth_m.values[k] / truths[i].values[k]));
        unc.push_back(sim.uncertainty.values[k]);
      }
    std::vector<double> sorted = logerr;
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(sorted.size() / 2), sorted.end());
    const double median = sorted[sorted.size() / 2];
    scales.push_back(median);
    for (double& e : logerr) e = std::abs(e - median);
    s.uncertainty_rank_corr += spearman(unc, logerr);
  }
  s.abs_rel /= static_cast<double>(inputs.size());
  s.uncertainty_rank_corr /= static_cast<double>(inputs.size());
  const double m = std::accumulate(scales.begin(), scales.end(), 0.0) / static_cast<double>(scales.size());
  for (double x : scales) s.log_scale_std += (x - m) * (x - m);
  s.log_scale_std = std::sqrt(s.log_scale_std / static_cast<double>(scales.size()));
  return s;
}

// The layered model is held to UniDepthV2-on-KITTI's AbsRel (0.05..0.07, or max_abs_rel) and a doubling at
// poor; the independent models to the band (0.05..0.08), "about twice" (1.6..2.6) and an uncertainty
// that knows less of their error (rank correlation > 0.15; dilated's, overconfident by design, knows only
// depth, noise and its mixed edges: > 0, i.e. no worse than uninformative).
inline void check_prior_levels(const std::vector<GridF>& inputs, const std::vector<GridF>& truths,
                               const std::string& what, double max_abs_rel = 0.07,
                               data::PriorModel model = data::PriorModel::kLayered) {
  const bool layered = model == data::PriorModel::kLayered;
  const PriorStats d = measure_prior(inputs, truths, PriorLevel::kDefault, model);
  const PriorStats p = measure_prior(inputs, truths, PriorLevel::kPoor, model);
  std::printf(
      "%s, %s: AbsRel default %.4f poor %.4f (x%.2f), log-scale std %.4f, uncertainty rank corr %.3f\n",
      what.c_str(), data::prior_model_name(model).c_str(), d.abs_rel, p.abs_rel, p.abs_rel / d.abs_rel,
      d.log_scale_std, d.uncertainty_rank_corr);
  EXPECT_GE(d.abs_rel, 0.05) << what;
  EXPECT_LE(d.abs_rel, layered ? max_abs_rel : 0.08) << what;
  EXPECT_GE(d.log_scale_std, 0.03) << what;
  EXPECT_GE(p.abs_rel / d.abs_rel, layered ? 1.8 : 1.6) << what;
  EXPECT_LE(p.abs_rel / d.abs_rel, layered ? 2.2 : 2.6) << what;
  const double min_rank_corr = layered ? 0.3 : model == data::PriorModel::kDilated ? 0.0 : 0.15;
  EXPECT_GT(d.uncertainty_rank_corr, min_rank_corr) << what;
}

}  // namespace i2p::test
