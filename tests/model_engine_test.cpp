// The network behind the engines: the hybrid (the geometric engine's pose as an external start, refined by
// the network) and the dpa engine (its prior-agreement check, batches from a checkpoint, bad inputs).
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <filesystem>

#include "i2p/engines/dpa_engine.hpp"
#include "i2p/engines/geometric_engine.hpp"
#include "i2p/eval/harness.hpp"
#include "i2p/geometry/metrics.hpp"
#include "i2p/model/network.hpp"
#include "model_test_samples.hpp"

namespace i2p::model {
namespace {

using namespace i2p::model::test;
using torch::indexing::Slice;

// ---- The hybrid: an external start (the geometric engine's pose) refined by the network -----------------

TEST(DpaNet, ExternalStartIsUsedAsTfAndTheGatedStagesStayNearIt) {
  torch::manual_seed(17);
  auto samples = synthetic_samples(2, 15);
  ModelConfig c = ModelConfig::small();
  c.external_coarse = true;
  c.gn_prior_m = 0.3;
  c.gn_prior_deg = 0.5;
  c.lambda_reproj = 1.0;
  DpaNet net(c);
  auto in = inputs_of(samples, c);
  EXPECT_THROW(net->forward(in), std::invalid_argument) << "no T_init";
  std::mt19937_64 rng(3);
  std::vector<geometry::Pose> starts;
  for (const auto& s : samples) starts.push_back(perturb_start(s.T_cam_cloud_gt, c, rng));
  in.T_init = poses_to_tensor(starts);
  auto out = net->forward(in);
  EXPECT_TRUE(torch::equal(out.T_coarse, in.T_init));
  EXPECT_FALSE(out.frustum_logits.defined());
  // Untrained correspondences barely move the start: gate sigmoid(-3) and the prior.
  for (int64_t b = 0; b < 2; ++b) {
    const auto moved =
        geometry::pose_error(pose_from_tensor(out.T_final()[b]), starts[static_cast<size_t>(b)]);
    EXPECT_LT(moved.rte_m, 0.5) << b;
    EXPECT_LT(moved.rre_deg, 2.0) << b;
  }
  // Query anchors: the correspondences are spread over the image and, untrained, agree with the start.
  for (const auto& st : out.stages) {
    auto proj = project_points(st.kp3d, in.T_init, in.K);
    auto r = (proj.uv - st.kp2d).norm(2, -1);
    const double spread = st.kp2d.std(1).norm(2, -1).min().item<double>();
    const double agree = r.median().item<double>();
    std::printf(
        "stage at level %d: 2D keypoints spread %.0f px, median reprojection under the start %.1f px\n",
        st.level, spread, agree);
    EXPECT_GT(spread, 80.0);
    EXPECT_LT(agree, 40.0);  // within the anchor width (anchor_sigma_px)
  }
  auto loss = compute_loss(out, in, ground_truth(samples), c);
  EXPECT_GT(loss.reproj, 0.0);
  EXPECT_EQ(loss.frustum, 0.0);
  loss.total.backward();
  // The refinement learns: decoder stages, PVL, the gates, the queries, the finest RMDE and both backbones'
  // first stages (the coarse branch and the level-3 features it alone reads are not run).
  int checked = 0;
  for (const auto& p : net->named_parameters()) {
    const std::string& k = p.key();
    bool refine = false;
    for (const char* prefix :
         {"stage", "pvl", "gates", "queries", "point_pe", "rmde0", "image.stem", "points.input"})
      refine = refine || k.rfind(prefix, 0) == 0;
    if (!refine) continue;
    ++checked;
    ASSERT_TRUE(p.value().grad().defined()) << k;
    EXPECT_GT(p.value().grad().abs().sum().item<double>(), 0.0) << k;
  }
  EXPECT_GT(checked, 20);
}

TEST(DpaNet, StartPerturbationHasTheConfiguredSpreadAndTheReprojectionTermMeasuresCorrespondences) {
  ModelConfig c = ModelConfig::small();
  c.init_noise_ground_m = 2.0;
  c.init_noise_height_m = 0.1;
  c.init_noise_yaw_deg = 4.0;
  c.init_noise_tilt_deg = 0.0;
  const geometry::Pose T_cam_cloud = geometry::Pose::from_yaw_y(0.7, {3.0, 1.5, -8.0});
  const Eigen::Vector3d c0 = T_cam_cloud.inverse().translation_m();
  std::mt19937_64 rng(5);
  double sx = 0, sy = 0, syaw = 0;
  const int n = 4000;
  for (int i = 0; i < n; ++i) {
    const geometry::Pose p = perturb_start(T_cam_cloud, c, rng);
    const Eigen::Vector3d d = p.inverse().translation_m() - c0;
    sx += d.x() * d.x();
    sy += d.y() * d.y();
    const auto e = geometry::pose_error(p, T_cam_cloud);
    syaw += e.rre_deg * e.rre_deg;  // pure yaw: the geodesic angle is |yaw|
  }
  EXPECT_NEAR(std::sqrt(sx / n), 2.0, 0.1);
  EXPECT_NEAR(std::sqrt(sy / n), 0.1, 0.01);
  EXPECT_NEAR(std::sqrt(syaw / n), 4.0, 0.25);
  ModelConfig zero = c;
  zero.init_noise_ground_m = zero.init_noise_height_m = zero.init_noise_yaw_deg = 0;
  EXPECT_TRUE(perturb_start(T_cam_cloud, zero, rng).is_approx(T_cam_cloud, 1e-9));

  // Reprojection term: ~0 for correspondences exact under T_gt, log(1 + 32 / 16) for a 32 px shift.
  auto samples = synthetic_samples(1, 16);
  ModelConfig rc = ModelConfig::small();
  rc.lambda_reproj = 1.0;
  rc.reproj_scale_px = 16.0;
  auto in = inputs_of(samples, rc);
  auto T_gt = ground_truth(samples);
  auto X = in.levels[0].points.index({Slice(0, 20)}).unsqueeze(0);
  auto proj = project_points(X, T_gt, in.K);
  NetworkOutputs o;
  o.T_coarse = T_gt;
  StageOutput st;
  st.T = T_gt;
  auto front = proj.z > rc.gn_min_depth_m;  // points behind the camera are clamped, so keep those in front
  st.kp3d = X.index({front}).unsqueeze(0);
  st.kp2d = proj.uv.index({front}).unsqueeze(0);
  ASSERT_GT(st.kp3d.size(1), 3);
  o.stages.push_back(st);
  EXPECT_NEAR(compute_loss(o, in, T_gt, rc).reproj, 0.0, 1e-3);
  o.stages[0].kp2d = o.stages[0].kp2d + torch::tensor({32.0f, 0.0f});
  EXPECT_NEAR(compute_loss(o, in, T_gt, rc).reproj, std::log(3.0), 1e-3);
}

TEST(DpaEngine, PriorAgreementSeparatesTheTruePoseFromAWrongOne) {
  auto samples = synthetic_samples(2, 12);
  for (const auto& s : samples) {
    auto right = engines::prior_agreement(s.input, s.T_cam_cloud_gt);
    EXPECT_GE(right.tested, 100);
    EXPECT_GT(right.share, 0.5) << s.frame_id;
    auto wrong =
        engines::prior_agreement(s.input, geometry::Pose::from_yaw_y(1.2, {3, 0, -4}) * s.T_cam_cloud_gt);
    EXPECT_LT(wrong.share, 0.3) << s.frame_id;
    std::printf("%s: agreement %.2f of %d (true pose), %.2f of %d (wrong pose)\n", s.frame_id.c_str(),
                right.share, right.tested, wrong.share, wrong.tested);
    // A prior 20 % too deep fails the 10 % tolerance beyond 5 m; told its scale, the check agrees again.
    data::RegistrationInput scaled = s.input;
    data::DepthPrior deeper = *scaled.prior;
    for (auto& d : deeper.depth_m.values) d *= 1.2f;
    scaled.prior = std::move(deeper);
    const auto unscaled = engines::prior_agreement(scaled, s.T_cam_cloud_gt);
    const auto compensated = engines::prior_agreement(scaled, s.T_cam_cloud_gt, 4000, 1.2);
    EXPECT_LT(unscaled.share, right.share - 0.2) << s.frame_id;
    EXPECT_NEAR(compensated.share, right.share, 0.1) << s.frame_id;
  }
}

TEST(DpaEngine, RunsABatchFromACheckpointAndAnswersBadInputsAlone) {
  torch::manual_seed(13);
  ModelConfig c = ModelConfig::small();
  DpaNet net(c);
  const auto path = (std::filesystem::temp_directory_path() / "i2p_engine_test.pt").string();
  ASSERT_TRUE(save_checkpoint(net, path, {1, "unit test"}).ok());
  engines::EngineOptions eo;
  eo.checkpoint = path;
  auto engine = engines::make_engine("dpa", eo);
  ASSERT_TRUE(engine.ok()) << engine.error().message;
  auto samples = synthetic_samples(2, 14);
  data::RegistrationInput small_image = samples[1].input;
  small_image.image.width = 256;
  small_image.camera.width = 256;
  std::vector<const data::RegistrationInput*> batch{&samples[0].input, &small_image, &samples[1].input};
  auto results = (*engine)->register_batch(batch);
  ASSERT_EQ(results.size(), 3u);
  EXPECT_TRUE(results[0].status.ok());
  EXPECT_TRUE(results[2].status.ok());
  ASSERT_FALSE(results[1].status.ok());
  EXPECT_NE(results[1].status.error().message.find("512x160"), std::string::npos)
      << results[1].status.error().message;
  EXPECT_TRUE(results[0].T_cam_cloud.translation_m().allFinite());
  EXPECT_FALSE(engines::make_engine("dpa", {}).ok()) << "no checkpoint";
  std::filesystem::remove(path);
}

TEST(DpaEngine, ExternalStartCheckpointRefinesTheGeometricPoseAndKeepsItUnlessTheCheckPrefersTheRefinement) {
  torch::manual_seed(18);
  ModelConfig c = ModelConfig::small();
  c.external_coarse = true;  // with the solver prior of the README's training command
  c.gn_prior_m = 0.3;
  c.gn_prior_deg = 0.5;
  DpaNet net(c);
  const auto path = (std::filesystem::temp_directory_path() / "i2p_hybrid_test.pt").string();
  ASSERT_TRUE(save_checkpoint(net, path, {1, "unit test"}).ok());
  auto samples = synthetic_samples(2, 14);
  std::vector<const data::RegistrationInput*> batch{&samples[0].input, &samples[1].input};
  auto geometric = engines::make_geometric_engine()->register_batch(batch);
  engines::EngineOptions eo;
  eo.checkpoint = path;
  auto better = engines::make_engine("dpa", eo);
  ASSERT_TRUE(better.ok()) << better.error().message;
  eo.settings = {"accept=always"};
  auto always = engines::make_engine("dpa", eo);
  ASSERT_TRUE(always.ok());
  eo.settings = {"accept=sometimes"};
  EXPECT_FALSE(engines::make_engine("dpa", eo).ok());
  auto rb = (*better)->register_batch(batch);
  auto ra = (*always)->register_batch(batch);
  for (size_t i = 0; i < batch.size(); ++i) {
    ASSERT_TRUE(rb[i].status.ok()) << rb[i].status.error().message;
    ASSERT_TRUE(ra[i].status.ok());
    ASSERT_FALSE(rb[i].stages.empty());
    EXPECT_EQ(rb[i].stages.front().stage, "geometric_start");
    EXPECT_EQ(rb[i].confident, geometric[i].confident) << "the geometric engine's flag";
    const double a_start = engines::prior_agreement(*batch[i], geometric[i].T_cam_cloud).share;
    EXPECT_GE(engines::prior_agreement(*batch[i], rb[i].T_cam_cloud).share, a_start) << i;
    // Untrained and gated: the network's own pose stays within a metre of its start.
    EXPECT_LT(geometry::pose_error(ra[i].T_cam_cloud, geometric[i].T_cam_cloud).rte_m, 1.0) << i;
  }
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace i2p::model
