#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "i2p/engines/geometric_engine.hpp"
#include "i2p/eval/harness.hpp"
#include "test_support.hpp"

using namespace i2p;

namespace {

// A small protocol dataset in memory: one random frame, n perturbations.
class TinySource final : public eval::SampleSource {
 public:
  explicit TinySource(size_t n) : n_(n) {
    data::ImageRgb8 img{200, 80, std::vector<std::uint8_t>(200 * 80 * 3, 90)};
    data::PointCloud cloud;
    cloud.xyz_m = Eigen::Matrix3Xf::Random(3, 3000) * 30;
    settings_.crop_width = 96;
    settings_.crop_height = 32;
    settings_.num_points = 1024;
    frame_ =
        data::make_protocol_frame("tiny", std::move(img), {300, 300, 100, 40, 200, 80}, {}, cloud, settings_);
  }
  size_t size() const override { return n_; }
  std::string data_name() const override { return "tiny"; }
  std::string prior_label() const override { return "none"; }
  Result<data::Sample> sample(size_t i) const override {
    auto s = data::make_sample(frame_, settings_, data::CropMode::kCentre, 77 + i);
    if (s) s->input.id = "tiny#" + std::to_string(i);
    return s;
  }

 private:
  size_t n_;
  data::ProtocolSettings settings_;
  data::ProtocolFrame frame_;
};

class BrokenEngine final : public engines::Engine {
 public:
  std::string name() const override { return "broken"; }
  std::vector<engines::RegistrationResult> register_batch(
      std::span<const data::RegistrationInput* const>) const override {
    return {};
  }
};

class FailingEngine final : public engines::Engine {
 public:
  std::string name() const override { return "failing"; }
  std::vector<engines::RegistrationResult> register_batch(
      std::span<const data::RegistrationInput* const> b) const override {
    std::vector<engines::RegistrationResult> out(b.size());
    for (auto& r : out) r.status = invalid_argument("no");
    return out;
  }
};

eval::EvalReport run(const std::string& engine_name, size_t n, int threads, int batch) {
  TinySource source(n);
  eval::GroundTruthTable gt;
  engines::EngineOptions eo;
  eo.ground_truth = gt.lookup();
  auto engine = engines::make_engine(engine_name, eo);
  EXPECT_TRUE(engine.ok());
  eval::EvalOptions opts;
  opts.threads = threads;
  opts.batch = batch;
  auto rep = eval::evaluate(**engine, source, gt, opts);
  EXPECT_TRUE(rep.ok()) << rep.error().message;
  return *rep;
}

struct Cli {
  int exit_code;
  std::string output;
};

Cli run_cli(const std::string& args) {
  const std::string cmd = std::string(I2P_EVAL_BINARY) + " --no-progress " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  std::string out;
  char buf[4096];
  while (size_t k = fread(buf, 1, sizeof buf, p)) out.append(buf, k);
  const int status = pclose(p);
  return {WEXITSTATUS(status), out};
}

}  // namespace

TEST(Harness, OracleIsPerfect) {
  const auto rep = run("oracle", 30, 2, 1);
  EXPECT_EQ(rep.summary.n, 30);
  EXPECT_NEAR(rep.summary.rte_m.mean, 0, 1e-6);
  EXPECT_NEAR(rep.summary.rre_deg.mean, 0, 1e-4);
  EXPECT_DOUBLE_EQ(rep.summary.acc_percent, 100.0);
  EXPECT_EQ(rep.engine_errors, 0);
}

TEST(Harness, IdentityFailsOnTheProtocol) {
  const auto rep = run("identity", 100, 1, 1);
  EXPECT_LT(rep.summary.acc_percent, 5.0);
  EXPECT_GT(rep.summary.rte_m.mean, 3.0);     // |t| of U(-10, 10)^2 has mean ~7.7 m
  EXPECT_GT(rep.summary.rre_deg.mean, 60.0);  // |yaw| of U(-180, 180) has mean 90
}

// The diagnostic --init-from-truth hands the engine the true pose: identity (which returns its initial guess)
// becomes exact, and the camera-centre error it records is zero; without it, that error has the pose's size.
TEST(Harness, InitFromGroundTruthAndCentreError) {
  TinySource source(12);
  eval::GroundTruthTable gt;
  auto engine = engines::make_engine("identity", {});
  ASSERT_TRUE(engine.ok());
  eval::EvalOptions opts;
  opts.init_from_ground_truth = true;
  auto rep = eval::evaluate(**engine, source, gt, opts);
  ASSERT_TRUE(rep.ok());
  EXPECT_DOUBLE_EQ(rep->summary.acc_percent, 100.0);
  for (const auto& r : rep->records) EXPECT_LT(r.centre_error_cam_m.norm(), 1e-6);
  opts.init_from_ground_truth = false;
  rep = eval::evaluate(**engine, source, gt, opts);
  ASSERT_TRUE(rep.ok());
  for (const auto& r : rep->records) {
    EXPECT_NEAR(r.centre_error_cam_m.norm(), r.error.rte_m, 1e-6 + 1e-9 * r.error.rte_m);
    EXPECT_NEAR(r.rotation_error_cam_deg.norm(), r.error.rre_geodesic_deg, 1e-6);
  }
}

// Engine settings from text: applied to the geometric engine, refused with the key named otherwise.
TEST(Harness, EngineSettingsAreCheckedAndNamed) {
  engines::EngineOptions eo;
  eo.settings = {"candidates=3", "smooth_scale=false"};
  EXPECT_TRUE(engines::make_engine("geometric", eo).ok());
  eo.settings = {"candidatez=3"};
  auto e = engines::make_engine("geometric", eo);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.error().message.find("candidatez"), std::string::npos) << e.error().message;
  EXPECT_NE(e.error().message.find("edge_weight"), std::string::npos) << "the known keys are listed";
  eo.settings = {"candidates=three"};
  e = engines::make_engine("geometric", eo);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.error().message.find("'three'"), std::string::npos) << e.error().message;
  eo.settings = {"candidates"};
  EXPECT_FALSE(engines::make_engine("geometric", eo).ok());
  eo.settings = {"candidates=3"};
  EXPECT_FALSE(engines::make_engine("identity", eo).ok());  // identity has no settings
  engines::GeometricSettings gs;
  ASSERT_TRUE(engines::set_geometric_setting(gs, "edge_weight", "2.5").ok());
  EXPECT_DOUBLE_EQ(gs.edge_weight, 2.5);
  ASSERT_TRUE(engines::set_geometric_setting(gs, "global_search", "false").ok());
  EXPECT_FALSE(gs.global_search);
  EXPECT_NE(engines::geometric_settings_text(gs).find("edge_weight = 2.5"), std::string::npos);
  EXPECT_FALSE(engines::set_geometric_setting(gs, "global_search", "maybe").ok());
  // Every field is listed once ("key = value" lines), so the printed configuration is the effective one.
  std::istringstream lines(engines::geometric_settings_text(gs));
  std::set<std::string> keys;
  for (std::string line; std::getline(lines, line);) {
    const std::string key = line.substr(0, line.find(" = "));
    EXPECT_TRUE(keys.insert(key).second) << key << " is listed twice";
  }
  EXPECT_GT(keys.size(), 50u);
}

TEST(Harness, ThreadsAndBatchesDoNotChangeResults) {
  const auto a = run("identity", 17, 1, 1), b = run("identity", 17, 2, 4);
  ASSERT_EQ(a.records.size(), b.records.size());
  for (size_t i = 0; i < a.records.size(); ++i) {
    EXPECT_EQ(a.records[i].id, b.records[i].id);
    EXPECT_DOUBLE_EQ(a.records[i].error.rte_m, b.records[i].error.rte_m);
  }
  EXPECT_DOUBLE_EQ(a.summary.rre_deg.mean, b.summary.rre_deg.mean);
}

TEST(Harness, EngineErrorsAndContractViolations) {
  TinySource source(5);
  eval::GroundTruthTable gt;
  auto broken = eval::evaluate(BrokenEngine{}, source, gt, {});
  ASSERT_FALSE(broken.ok());
  EXPECT_NE(broken.error().message.find("returned 0 results for 1 inputs"), std::string::npos);
  auto failing = eval::evaluate(FailingEngine{}, source, gt, {});
  ASSERT_TRUE(failing.ok());
  EXPECT_EQ(failing->engine_errors, 5);
  EXPECT_DOUBLE_EQ(failing->summary.acc_percent, 0.0);
  EXPECT_FALSE(engines::make_engine("nope", {}).ok());
  EXPECT_FALSE(engines::make_engine("oracle", {}).ok());  // no ground truth outside a harness
}

TEST(Harness, PercentilesLikeNumpy) {
  EXPECT_DOUBLE_EQ(eval::percentile({4, 1, 3, 2}, 50), 2.5);
  std::vector<double> v;
  for (int i = 1; i <= 100; ++i) v.push_back(i);
  EXPECT_NEAR(eval::percentile(v, 95), 95.05, 1e-12);
}

TEST(EvalCli, KittiOracleAndIdentityWithJsonAndCsv) {
  I2P_REQUIRE_KITTI();
  const std::string root = i2p::test::kitti_root().string();
  const auto json_path = std::filesystem::temp_directory_path() / "i2p_eval_test.json";
  const auto csv_path = std::filesystem::temp_directory_path() / "i2p_eval_test.csv";
  auto oracle = run_cli("--engine oracle --data kitti --root " + root +
                        " --frames 000001,000003 --perturbations 3 --seed 5 --json " + json_path.string() +
                        " --csv " + csv_path.string());
  ASSERT_EQ(oracle.exit_code, 0) << oracle.output;
  std::ifstream jf(json_path);
  const auto j = nlohmann::json::parse(jf);
  for (const char* key : {"engine", "data", "n", "rte_mean_m", "rte_std_m", "rre_mean_deg", "rre_std_deg",
                          "rre_geodesic_mean_deg", "acc_percent", "latency_ms_median", "latency_ms_p95"})
    EXPECT_TRUE(j.contains(key)) << key;
  EXPECT_EQ(j["engine"], "oracle");
  EXPECT_EQ(j["data"], "kitti");
  EXPECT_EQ(j["n"], 6);
  EXPECT_DOUBLE_EQ(j["acc_percent"].get<double>(), 100.0);
  EXPECT_NEAR(j["rte_mean_m"].get<double>(), 0.0, 1e-6);
  std::ifstream cf(csv_path);
  int lines = 0;
  for (std::string line; std::getline(cf, line);) ++lines;
  EXPECT_EQ(lines, 7);  // header + 6 samples

  auto identity = run_cli("--engine identity --data kitti --root " + root + " --perturbations 10 --json " +
                          json_path.string());
  ASSERT_EQ(identity.exit_code, 0) << identity.output;
  std::ifstream jf2(json_path);
  const auto j2 = nlohmann::json::parse(jf2);
  EXPECT_EQ(j2["n"], 40);  // 4 frames x 10
  EXPECT_LT(j2["acc_percent"].get<double>(), 10.0);
  EXPECT_NE(identity.output.find("| identity | kitti |"), std::string::npos);
  std::filesystem::remove(json_path);
  std::filesystem::remove(csv_path);
}

TEST(EvalCli, BadArgumentsAreNamed) {
  auto r = run_cli("--engine identity --data kitti --root /nonexistent");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--root /nonexistent"), std::string::npos) << r.output;
  r = run_cli("--engine warp --data kitti --root /tmp");
  EXPECT_NE(r.exit_code, 0);
  r = run_cli("--engine identity --data kitti --root /tmp --prior magic");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("--prior 'magic'"), std::string::npos) << r.output;
  r = run_cli("--engine identity --data kitti");
  EXPECT_NE(r.output.find("--root is required"), std::string::npos) << r.output;
  r = run_cli("--engine geometric --data synthetic --count 1 --set bev_sise=64");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("'bev_sise' is unknown"), std::string::npos) << r.output;
}
