// The DPA-I2P network's parts (RMDE, PVL, CQP, pose solver) and the whole model (shapes, gradients,
// checkpoints, a short training run on synthetic data); its engines: model_engine_test.cpp.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <filesystem>

#include "i2p/engines/dpa_engine.hpp"
#include "i2p/eval/harness.hpp"
#include "i2p/geometry/metrics.hpp"
#include "i2p/model/network.hpp"
#include "i2p/model/point_ops.hpp"
#include "model_test_samples.hpp"

namespace i2p::model {
namespace {

using namespace i2p::model::test;
using torch::indexing::None;
using torch::indexing::Slice;

torch::Tensor intrinsics(int64_t B, double f, double cx, double cy) {
  auto K = torch::zeros({B, 3, 3});
  K.index_put_({Slice(), 0, 0}, f);
  K.index_put_({Slice(), 1, 1}, f);
  K.index_put_({Slice(), 0, 2}, cx);
  K.index_put_({Slice(), 1, 2}, cy);
  K.index_put_({Slice(), 2, 2}, 1.0);
  return K;
}

ModelConfig rmde_config(int samples) {
  ModelConfig c = ModelConfig::small();
  c.rmde_samples = samples;
  return c;
}

// ---- RMDE -------------------------------------------------------------------------------------------------

TEST(Rmde, RadiusShrinksAsConfidenceGrowsAndSamplesStayAboveEps) {
  torch::manual_seed(1);
  ModelConfig c = rmde_config(5);
  Rmde rmde(c, 0);
  const int64_t H = 4, W = 8;
  auto f = torch::randn({1, c.feature_dim, H, W});
  auto depth = torch::full({1, 1, H, W}, 0.2);  // close surface: D - s_max < 0 for low confidence
  auto conf = torch::linspace(0.0, 1.0, H * W).view({1, 1, H, W});
  auto out = rmde->forward(f, depth, conf, intrinsics(1, 100, 4, 2));
  auto r = out.radius[0];
  EXPECT_TRUE((r.index({Slice(1, None)}) < r.index({Slice(0, -1)})).all().item<bool>()) << r;
  EXPECT_NEAR(r[0].item<double>(), c.rmde_s_max_m[0], 1e-6);
  EXPECT_NEAR(r[-1].item<double>(), c.rmde_s_min_m[0], 1e-6);
  EXPECT_GE(out.z.min().item<double>(), c.rmde_eps - 1e-9);
  EXPECT_NEAR(out.z.min().item<double>(), c.rmde_eps, 1e-6) << "the clamp at eps must be reached here";
}

TEST(Rmde, OffsetIsZeroAtRhoZeroAndWeightsFollowConfidence) {
  torch::manual_seed(2);
  ModelConfig c = rmde_config(5);  // rho = -1, -0.5, 0, 0.5, 1
  Rmde rmde(c, 1);
  const int64_t H = 2, W = 4;
  auto f = torch::randn({1, c.feature_dim, H, W});
  auto depth = torch::full({1, 1, H, W}, 20.0);
  auto K = intrinsics(1, 50, 2, 1);
  auto sure = rmde->forward(f, depth, torch::ones({1, 1, H, W}), K);
  EXPECT_LT(sure.dz.index({0, Slice(), 2}).abs().max().item<double>(), 1e-6);
  EXPECT_TRUE(torch::allclose(sure.weights.sum(-1), torch::ones({1, H * W}), 1e-5, 1e-6));
  EXPECT_TRUE((sure.weights.argmax(-1) == 2).all().item<bool>())
      << "C-bar = 1 peaks at the predicted surface";
  auto w0 = sure.weights[0][0];
  EXPECT_TRUE((w0[2] > w0[1]).item<bool>() && (w0[1] > w0[0]).item<bool>() && (w0[2] > w0[3]).item<bool>() &&
              (w0[3] > w0[4]).item<bool>())
      << "weights fall away from the surface: " << w0;

  auto unsure = rmde->forward(f, depth, torch::zeros({1, 1, H, W}), K);
  EXPECT_TRUE(torch::allclose(unsure.weights, torch::full_like(unsure.weights, 0.2), 1e-6, 1e-6))
      << "C-bar = 0: uniform";
  EXPECT_TRUE(torch::equal(unsure.features, f)) << "C-bar = 0 leaves the image feature unchanged";
  EXPECT_FALSE(torch::allclose(sure.features, f))
      << "C-bar = 1 must change it (else the test above proves nothing)";
}

TEST(Rmde, EveryVariantRunsAndNoneIsIdentity) {
  for (auto v : {RmdeVariant::kNone, RmdeVariant::kRawDepth, RmdeVariant::kDepthRay,
                 RmdeVariant::kSurfacePoint, RmdeVariant::kUniformRays, RmdeVariant::kFull}) {
    ModelConfig c = ModelConfig::small();
    c.rmde = v;
    Rmde rmde(c, 2);
    auto f = torch::randn({2, c.feature_dim, 3, 5});
    auto out = rmde->forward(f, torch::full({2, 1, 3, 5}, 10.0), torch::full({2, 1, 3, 5}, 0.7),
                             intrinsics(2, 20, 2, 1));
    ASSERT_EQ(out.features.sizes(), f.sizes()) << to_string(v);
    EXPECT_EQ(torch::equal(out.features, f), v == RmdeVariant::kNone) << to_string(v);
  }
}

// ---- PVL --------------------------------------------------------------------------------------------------

TEST(Pvl, InvalidProjectionsAndDisabledStagesKeepFeaturesAndTheUpdateIsBounded) {
  torch::manual_seed(3);
  const int64_t h = 4, w = 8, C = 16;
  Pvl pvl(C, C);
  auto feats = torch::randn({1, 3, C});
  // Point 0 in front and inside, point 1 behind the camera, point 2 in front but outside the grid.
  auto pts = torch::tensor({0.0f, 0.0f, 10.0f, 0.0f, 0.0f, -5.0f, 50.0f, 0.0f, 1.0f}).view({1, 3, 3});
  auto mask = torch::ones({1, 3}, torch::kBool);
  auto tokens = torch::randn({1, h * w, C});
  auto K = intrinsics(1, 4, 3.5, 1.5);
  auto T = torch::eye(4).unsqueeze(0);
  auto out = pvl->forward(feats, pts, mask, tokens, h, w, K, T, true);
  EXPECT_FALSE(torch::allclose(out[0][0], feats[0][0]));
  EXPECT_TRUE(torch::equal(out[0][1], feats[0][1])) << "behind the camera";
  EXPECT_TRUE(torch::equal(out[0][2], feats[0][2])) << "outside the grid";
  EXPECT_TRUE(torch::equal(pvl->forward(feats, pts, mask, tokens, h, w, K, T, false), feats)) << "delta = 0";
  auto padded = pvl->forward(feats, pts, torch::zeros({1, 3}, torch::kBool), tokens, h, w, K, T, true);
  EXPECT_TRUE(torch::equal(padded, feats)) << "padding";
  // |tanh(w) * z| <= |z|: the update at any modulation is bounded by the one at tanh(w) = 1.
  torch::NoGradGuard ng;
  auto wm = pvl->modulation();
  wm.fill_(50.0);
  auto full = pvl->forward(feats, pts, mask, tokens, h, w, K, T, true) - feats;
  wm.fill_(0.3);
  auto part = pvl->forward(feats, pts, mask, tokens, h, w, K, T, true) - feats;
  EXPECT_TRUE((part.abs() <= full.abs() + 1e-6).all().item<bool>());
  EXPECT_TRUE(torch::allclose(part, full * std::tanh(0.3), 1e-5, 1e-6));
}

// ---- CQP --------------------------------------------------------------------------------------------------

TEST(Cqp, SupportPriorIsNonNegativePeaksAtProjectionsAndIsZeroWithoutPoints) {
  const int64_t h = 10, w = 20;
  auto K = intrinsics(1, 10, 0, 0);
  // A point at camera (x, y, z) = (0.7, 0.3, 1) projects to (7, 3).
  auto pts = torch::tensor({0.7f, 0.3f, 1.0f}).view({1, 1, 3});
  auto s = support_prior(pts, torch::ones({1, 1}, torch::kBool), torch::eye(4).unsqueeze(0), K, h, w, 1.5);
  ASSERT_EQ(s.sizes(), (std::vector<int64_t>{1, h * w}));
  EXPECT_GE(s.min().item<double>(), 0.0);
  EXPECT_EQ(s.argmax(1).item<int64_t>(), 3 * w + 7);
  EXPECT_NEAR(s.max().item<double>(), 1.0, 1e-6);
  EXPECT_LT(s[0][0].item<double>(), 1e-6) << "far cells get ~0";
  auto none =
      support_prior(pts, torch::zeros({1, 1}, torch::kBool), torch::eye(4).unsqueeze(0), K, h, w, 1.5);
  EXPECT_EQ(none.abs().sum().item<double>(), 0.0);
}

TEST(Cqp, HeatmapRowsSumToOneAndPrunedCellsGetNothing) {
  torch::manual_seed(4);
  const int64_t B = 2, Q = 6, HW = 12, Np = 9, C = 16;
  DecoderStage stage(C, 4, 2);
  auto grid = torch::rand({HW, 2}) * 100;
  auto support = torch::rand({B, HW});
  auto prune = support < 0.3;
  auto mask = torch::ones({B, Np}, torch::kBool);
  mask.index_put_({1, Slice(5, None)}, false);
  auto out = stage->forward(torch::randn({B, Q, C}), torch::randn({B, HW, C}), torch::randn({B, Np, C}), mask,
                            torch::randn({B, Np, 3}), grid, support, 1.0, 1e-4, prune);
  EXPECT_TRUE(torch::allclose(out.heat.sum(-1), torch::ones({B, Q}), 1e-5, 1e-6));
  EXPECT_EQ(out.heat.masked_select(prune.unsqueeze(1).expand({B, Q, HW})).abs().sum().item<double>(), 0.0);
  EXPECT_TRUE(torch::isfinite(out.kp2d).all().item<bool>());
  // 2D keypoints are convex combinations of the kept cells; 3D keypoints ignore padded points.
  EXPECT_GE(out.kp2d.min().item<double>(), 0.0);
  EXPECT_LE(out.kp2d.max().item<double>(), 100.0);
  auto pts2 = torch::randn({B, Np, 3});
  auto far = pts2.clone();
  far.index_put_({1, Slice(5, None)}, 1e6);
  torch::manual_seed(5);
  auto q = torch::randn({B, Q, C}), xi = torch::randn({B, HW, C}), xp = torch::randn({B, Np, C});
  auto a = stage->forward(q, xi, xp, mask, pts2, grid, {}, 0.0, 1e-4, {});
  auto b = stage->forward(q, xi, xp, mask, far, grid, {}, 0.0, 1e-4, {});
  EXPECT_TRUE(torch::allclose(a.kp3d, b.kp3d));
}

// ---- Pose solver ------------------------------------------------------------------------------------------

torch::Tensor pose4(const Eigen::Vector3d& aa, const Eigen::Vector3d& t) {
  geometry::Pose p = geometry::Pose::from_axis_angle(aa, t);
  return poses_to_tensor(std::span<const geometry::Pose>(&p, 1)).to(torch::kDouble);
}

TEST(PoseSolver, ExactCorrespondencesFromAPerturbedStartRecoverThePose) {
  torch::manual_seed(6);
  const int64_t Q = 40;
  auto K = intrinsics(1, 350, 256, 80).to(torch::kDouble);
  auto T_gt = pose4({0.05, 1.2, -0.03}, {2.0, 0.3, -4.0});
  // Points in the camera frame, in front, then moved into the cloud frame.
  auto Xc =
      torch::stack({torch::rand({Q}) * 20 - 10, torch::rand({Q}) * 4 - 2, torch::rand({Q}) * 30 + 5}, -1)
          .to(torch::kDouble);
  auto R = T_gt.index({0, Slice(0, 3), Slice(0, 3)}), t = T_gt.index({0, Slice(0, 3), 3});
  auto X = torch::matmul(Xc - t, R).unsqueeze(0);  // R^T (x - t)
  auto u = project_points(X, T_gt, K).uv;
  auto T0 = torch::matmul(pose4({0.04, -0.08, 0.05}, {0.8, -0.2, 0.6}), T_gt);  // ~5 deg, ~1 m off
  auto T = weighted_pnp(X, u, torch::ones({1, Q}, torch::kDouble), K, T0, {10, 1e-4, 0.5, 8.0});
  EXPECT_LT((T - T_gt).abs().max().item<double>(), 1e-6) << T << T_gt;
  auto T_bad = weighted_pnp(X, u, torch::ones({1, Q}, torch::kDouble), K, T0, {1, 1e-4, 0.5, 8.0});
  EXPECT_GT((T_bad - T_gt).abs().max().item<double>(), 1e-6) << "one step must not already be exact";
}

TEST(PoseSolver, GradientsAreFiniteAndMatchFiniteDifferences) {
  torch::manual_seed(7);
  const int64_t Q = 8;
  auto K = intrinsics(1, 200, 100, 50).to(torch::kDouble);
  auto X = torch::stack({torch::rand({Q}) * 8 - 4, torch::rand({Q}) * 2 - 1, torch::rand({Q}) * 10 + 5}, -1)
               .to(torch::kDouble)
               .unsqueeze(0);
  auto T_true = pose4({0.02, 0.1, 0.0}, {0.3, 0.0, 0.5});
  auto u0 = (project_points(X, T_true, K).uv + torch::randn({1, Q, 2}, torch::kDouble) * 2.0).detach();
  auto w0 = (torch::rand({1, Q}, torch::kDouble) * 0.8 + 0.2).detach();
  auto T0 = torch::eye(4, torch::kDouble).unsqueeze(0);
  auto M = torch::randn({1, 4, 4}, torch::kDouble);
  const PnpSettings st{4, 1e-3, 0.5, 1e9};  // no Huber switch, so the objective is smooth
  auto objective = [&](const torch::Tensor& u, const torch::Tensor& w) {
    return (weighted_pnp(X, u, w, K, T0, st) * M).sum();
  };
  auto u = u0.clone().requires_grad_(true);
  auto w = w0.clone().requires_grad_(true);
  objective(u, w).backward();
  ASSERT_TRUE(torch::isfinite(u.grad()).all().item<bool>());
  ASSERT_TRUE(torch::isfinite(w.grad()).all().item<bool>());
  torch::NoGradGuard ng;
  const double h = 1e-6;
  for (int64_t q = 0; q < Q; q += 3) {
    auto up = u0.clone(), um = u0.clone();
    up.index_put_({0, q, 0}, u0[0][q][0].item<double>() + h);
    um.index_put_({0, q, 0}, u0[0][q][0].item<double>() - h);
    const double fd_u = (objective(up, w0) - objective(um, w0)).item<double>() / (2 * h);
    EXPECT_NEAR(u.grad()[0][q][0].item<double>(), fd_u, 1e-5 + 1e-4 * std::abs(fd_u)) << "u, query " << q;
    auto wp = w0.clone(), wn = w0.clone();
    wp.index_put_({0, q}, w0[0][q].item<double>() + h);
    wn.index_put_({0, q}, w0[0][q].item<double>() - h);
    const double fd_w = (objective(u0, wp) - objective(u0, wn)).item<double>() / (2 * h);
    EXPECT_NEAR(w.grad()[0][q].item<double>(), fd_w, 1e-5 + 1e-4 * std::abs(fd_w)) << "w, query " << q;
  }
}

TEST(PoseSolver, TheStartPriorHoldsTheStartAndTheUpdateReproducesThePose) {
  torch::manual_seed(16);
  const int64_t Q = 40;
  auto K = intrinsics(1, 350, 256, 80).to(torch::kDouble);
  auto T_gt = pose4({0.0, 0.4, 0.0}, {1.0, 0.2, -3.0});
  auto Xc =
      torch::stack({torch::rand({Q}) * 20 - 10, torch::rand({Q}) * 4 - 2, torch::rand({Q}) * 30 + 5}, -1)
          .to(torch::kDouble);
  auto R = T_gt.index({0, Slice(0, 3), Slice(0, 3)}), t = T_gt.index({0, Slice(0, 3), 3});
  auto X = torch::matmul(Xc - t, R).unsqueeze(0);
  auto u = project_points(X, T_gt, K).uv;
  auto T0 = torch::matmul(pose4({0.0, 0.02, 0.0}, {0.2, 0.0, 0.1}), T_gt);  // ~1 deg, ~0.2 m off
  auto w = torch::ones({1, Q}, torch::kDouble);
  // Without a prior the solver converges, and the returned update applied to the start gives its pose (to
  // first order: the steps' composition differs from one exponential in second-order terms only).
  torch::Tensor xi;
  auto T = weighted_pnp(X, u, w, K, T0, {10, 1e-4, 0.5, 8.0}, &xi);
  EXPECT_LT((T - T_gt).abs().max().item<double>(), 1e-6);
  EXPECT_LT((apply_twist(T0, xi) - T).abs().max().item<double>(), 5e-3);
  // Weak prior (10 m, 10 deg): still the truth within a few mm; a strong one (1 mm, 0.001 deg) keeps the
  // start.
  auto T_weak = weighted_pnp(X, u, w, K, T0, {10, 1e-4, 0.5, 8.0, 10.0, 10.0 * M_PI / 180});
  EXPECT_LT((T_weak - T_gt).index({0, Slice(0, 3), 3}).abs().max().item<double>(), 5e-3);
  auto T_strong = weighted_pnp(X, u, w * 1e-3, K, T0, {10, 1e-4, 0.5, 8.0, 1e-3, 1e-5 * M_PI / 180});
  EXPECT_LT((T_strong - T0).abs().max().item<double>(), 1e-3);
  EXPECT_GT((T0 - T_gt).abs().max().item<double>(), 0.1);
}

TEST(Losses, GeodesicAndPoseLossMeasureWhatTheySay) {
  auto A = pose4({0, 0, 0}, {0, 0, 0}), B = pose4({0, 0.3, 0}, {1, -2, 0.5});
  auto R = [](const torch::Tensor& T) { return T.index({Slice(), Slice(0, 3), Slice(0, 3)}); };
  EXPECT_NEAR(rotation_geodesic(R(A), R(B)).item<double>(), 0.3, 1e-6);
  EXPECT_NEAR(pose_loss(B, A, 2.0).item<double>(), 3.5 + 0.6, 1e-6);
  EXPECT_NEAR(pose_loss(A, A, 2.0).item<double>(), 0.0, 1e-3);
}

// ---- Config -----------------------------------------------------------------------------------------------

TEST(ModelConfig, TextRoundTripsAndBadInputIsNamed) {
  ModelConfig c = ModelConfig::small();
  c.rmde = RmdeVariant::kUniformRays;
  c.prune = PruneSchedule::kAll;
  c.pvl_stages = {true, false, true, false};
  auto back = ModelConfig::parse(c.to_text());
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(back->to_text(), c.to_text());
  auto bad = ModelConfig::parse("feature_dim = 30\nnum_heads = 4\n");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("num_heads"), std::string::npos) << bad.error().message;
  // Found by fuzz_model_config: zero heads divided by zero in the check of feature_dim.
  auto no_heads = ModelConfig::parse("num_heads = 0\n");
  ASSERT_FALSE(no_heads.ok());
  EXPECT_NE(no_heads.error().message.find("num_heads must be >= 1"), std::string::npos)
      << no_heads.error().message;
  auto unknown = ModelConfig::parse("colour = blue\n");
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(unknown.error().message.find("colour"), std::string::npos);
  auto typo = ModelConfig::parse("rmde = ful\n");
  ASSERT_FALSE(typo.ok());
  EXPECT_NE(typo.error().message.find("ful"), std::string::npos);
  EXPECT_NE(typo.error().message.find("uniform-rays or full"), std::string::npos) << typo.error().message;
  // A value from a file is quoted cut, not echoed whole.
  auto long_value = ModelConfig::parse("prune = " + std::string(5000, 'x') + "\n");
  ASSERT_FALSE(long_value.ok());
  EXPECT_LT(long_value.error().message.size(), 300u) << long_value.error().message.size();
  for (auto v : {RmdeVariant::kNone, RmdeVariant::kRawDepth, RmdeVariant::kDepthRay,
                 RmdeVariant::kSurfacePoint, RmdeVariant::kUniformRays, RmdeVariant::kFull})
    EXPECT_EQ(*parse_rmde_variant(to_string(v)), v);
}

// ---- Point operations -------------------------------------------------------------------------------------

TEST(PointOps, RadiusNeighborsMatchBruteForceAndThePyramidShrinks) {
  Eigen::Matrix3Xf pts = Eigen::Matrix3Xf::Random(3, 400) * 10.0f;
  auto nb = radius_neighbors(pts, pts, 2.0, 64);
  for (int i = 0; i < 400; i += 37) {
    int brute = 0;
    for (int j = 0; j < 400; ++j) brute += (pts.col(j) - pts.col(i)).norm() <= 2.0f;
    int found = 0;
    for (int m = 0; m < 64; ++m) found += nb[static_cast<size_t>(i * 64 + m)] < 400;
    EXPECT_EQ(found, std::min(brute, 64)) << i;
    EXPECT_EQ(nb[static_cast<size_t>(i * 64)], i) << "nearest first";
  }
  auto pyr = build_pyramid(pts, ModelConfig::small(), 1);
  for (int l = 1; l < kLevels; ++l) EXPECT_LT(pyr.levels[l].count(), pyr.levels[l - 1].count());
}

// ---- The whole model --------------------------------------------------------------------------------------

TEST(DpaNet, OutputShapesAtProtocolSizesForBatchTwo) {
  torch::manual_seed(8);
  auto samples = synthetic_samples(2, 3);
  ASSERT_EQ(samples[0].input.cloud.size(), 40960);
  for (const char* preset : {"small", "paper"}) {
    ModelConfig c = ModelConfig::preset(preset).value();
    DpaNet net(c);
    net->eval();
    torch::NoGradGuard ng;
    auto in = inputs_of(samples, c);
    auto out = net->forward(in);
    EXPECT_EQ(out.T_coarse.sizes(), (std::vector<int64_t>{2, 4, 4})) << preset;
    ASSERT_EQ(out.stages.size(), static_cast<size_t>(c.num_stages)) << preset;
    for (const auto& s : out.stages) {
      const int64_t hw = (160 >> (s.level + 2)) * (512 >> (s.level + 2));
      EXPECT_EQ(s.T.sizes(), (std::vector<int64_t>{2, 4, 4}));
      EXPECT_EQ(s.kp2d.sizes(), (std::vector<int64_t>{2, c.num_queries, 2}));
      EXPECT_EQ(s.kp3d.sizes(), (std::vector<int64_t>{2, c.num_queries, 3}));
      EXPECT_EQ(s.heat.sizes(), (std::vector<int64_t>{2, c.num_queries, hw}));
      EXPECT_TRUE(torch::isfinite(s.T).all().item<bool>()) << preset;
    }
    EXPECT_EQ(out.frustum_logits.size(0), in.levels[c.coarse_level].points.size(0));
  }
}

TEST(DpaNet, EveryParameterGetsAGradient) {
  torch::manual_seed(9);
  auto samples = synthetic_samples(2, 4);
  ModelConfig c = ModelConfig::small();
  DpaNet net(c);
  auto in = inputs_of(samples, c);
  auto loss = compute_loss(net->forward(in), in, ground_truth(samples), c);
  loss.total.backward();
  for (const auto& p : net->named_parameters()) {
    ASSERT_TRUE(p.value().grad().defined()) << p.key();
    EXPECT_TRUE(torch::isfinite(p.value().grad()).all().item<bool>()) << p.key();
    EXPECT_GT(p.value().grad().abs().sum().item<double>(), 0.0) << p.key();
  }
}

TEST(DpaNet, CheckpointSaveAndLoadGiveIdenticalOutputs) {
  torch::manual_seed(10);
  auto samples = synthetic_samples(1, 5);
  ModelConfig c = ModelConfig::small();
  c.rmde = RmdeVariant::kUniformRays;  // a non-default config must travel with the weights
  DpaNet net(c);
  net->eval();
  const auto path = (std::filesystem::temp_directory_path() / "i2p_model_test.pt").string();
  ASSERT_TRUE(save_checkpoint(net, path, {7, "unit test"}).ok());
  CheckpointInfo info;
  auto loaded = load_checkpoint(path, torch::kCPU, &info);
  ASSERT_TRUE(loaded.ok()) << loaded.error().message;
  EXPECT_EQ(info.epoch, 7);
  EXPECT_EQ(info.data, "unit test");
  EXPECT_EQ((*loaded)->config().to_text(), c.to_text());
  (*loaded)->eval();
  torch::NoGradGuard ng;
  auto in = inputs_of(samples, c);
  EXPECT_TRUE(torch::equal(net->forward(in).T_final(), (*loaded)->forward(in).T_final()));
  auto missing = load_checkpoint(path + ".nope", torch::kCPU);
  EXPECT_FALSE(missing.ok());
  std::filesystem::remove(path);
}

TEST(DpaNet, SmallModelTrainingLossFallsOnSyntheticData) {
  torch::manual_seed(11);
  torch::set_num_threads(2);
  auto samples = synthetic_samples(4, 6, data::CropMode::kRandom);
  ModelConfig c = ModelConfig::small();
  DpaNet net(c);
  net->train();
  torch::optim::Adam opt(net->parameters(), torch::optim::AdamOptions(1e-3).weight_decay(c.weight_decay));
  std::vector<double> losses;
  for (int step = 0; step < 24; ++step) {
    std::vector<data::Sample> batch{samples[static_cast<size_t>(step % 2) * 2],
                                    samples[static_cast<size_t>(step % 2) * 2 + 1]};
    auto in = inputs_of(batch, c, static_cast<std::uint64_t>(step));
    auto loss = compute_loss(net->forward(in), in, ground_truth(batch), c);
    opt.zero_grad();
    loss.total.backward();
    torch::nn::utils::clip_grad_norm_(net->parameters(), 10.0);
    opt.step();
    losses.push_back(loss.total.item<double>());
  }
  const double first = (losses[0] + losses[1] + losses[2] + losses[3]) / 4,
               last = (losses[20] + losses[21] + losses[22] + losses[23]) / 4;
  EXPECT_LT(last, 0.8 * first) << "first 4 steps " << first << ", last 4 steps " << last;
}

}  // namespace
}  // namespace i2p::model
