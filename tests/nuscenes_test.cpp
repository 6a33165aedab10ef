// The nuScenes loader on the synthetic devkit layout: the calibration chain, the sweeps, the errors, and the
// evaluation source. The synthetic layout's ground truth is checked against what was rendered (the exact
// depth of the camera image), not against the chain that produced the tables.
#include "i2p/data/nuscenes.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "i2p/data/npy.hpp"
#include "i2p/data/random.hpp"
#include "i2p/engines/engine.hpp"
#include "i2p/eval/harness.hpp"
#include "i2p/synth/nuscenes_writer.hpp"

namespace fs = std::filesystem;
using namespace i2p;
using geometry::Pose;

namespace {

Pose random_pose(data::Rng& rng, double t_scale) {
  const Eigen::Vector3d aa(rng.normal(0, 1), rng.normal(0, 1), rng.normal(0, 1));
  return Pose::from_axis_angle(
      aa, Eigen::Vector3d(rng.normal(0, t_scale), rng.normal(0, t_scale), rng.normal(0, t_scale)));
}

// A small synthetic nuScenes layout shared by the tests of this file: 2 scenes of 2 key frames, 10 sweeps
// apart. The camera fires up to 0.25 s off the LiDAR while the ego drives at 8..12 m/s, so a chain that
// skipped the ego's motion between the two timestamps would misplace the cloud by up to 3 m.
class NuscenesLayout : public ::testing::Test {
 protected:
  static fs::path root() {
    return fs::temp_directory_path() / ("i2p_nuscenes_test_" + std::to_string(::getpid()));
  }
  static void SetUpTestSuite() {
    fs::remove_all(root());
    synth::NuscenesSynthSettings s;
    s.samples_per_scene = 2;
    s.max_camera_offset_s = 0.25;
    s.min_speed_mps = 8;
    ASSERT_TRUE(synth::write_nuscenes_dataset(root(), 4, 20261218, s, 2).ok());
  }
  static void TearDownTestSuite() { fs::remove_all(root()); }

  // A copy of the layout to break (tables and files are small enough to copy).
  static fs::path broken_copy(const std::string& name) {
    const fs::path dir =
        fs::temp_directory_path() / ("i2p_nuscenes_broken_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::copy(root(), dir, fs::copy_options::recursive);
    return dir;
  }

  // Share of the cloud's points (camera frame) inside the image whose depth matches the rendered exact depth.
  static double depth_agreement(const data::NuscenesFrame& f, const Pose& T_cam_lidar,
                                const data::GridF& depth_gt) {
    const Eigen::Matrix3Xf p = T_cam_lidar.apply(f.cloud_lidar.xyz_m);
    long inside = 0, agree = 0;
    for (Eigen::Index i = 0; i < p.cols(); ++i) {
      const double z = p(2, i);
      if (z < 1.0) continue;
      const auto uv = f.camera.project(p.col(i).cast<double>());
      if (!uv) continue;
      const int c = static_cast<int>(std::lround(uv->x())), r = static_cast<int>(std::lround(uv->y()));
      if (c < 0 || r < 0 || c >= depth_gt.width || r >= depth_gt.height) continue;
      ++inside;
      const double d = depth_gt.at(c, r);
      if (d > 0 && std::abs(z - d) < 0.1 + 0.02 * z) ++agree;
    }
    return inside ? static_cast<double>(agree) / static_cast<double>(inside) : 0.0;
  }

  static data::GridF depth_gt(const data::NuscenesSampleRef& ref) {
    auto npy = data::read_npy(root() / "depth_gt" / (ref.camera_token + ".npy"));
    EXPECT_TRUE(npy.ok());
    auto g = data::grid_from_npy(*npy, "depth_gt");
    EXPECT_TRUE(g.ok());
    return *g;
  }

  static void rewrite_table(const fs::path& dir, const std::string& name,
                            const std::function<void(nlohmann::json&)>& edit) {
    const fs::path p = dir / "v1.0-mini" / (name + ".json");
    nlohmann::json j = nlohmann::json::parse(std::ifstream(p));
    edit(j);
    std::ofstream(p) << j.dump();
  }
};

}  // namespace

TEST(NuscenesChain, MatchesTheDevkitsStepByStepTransformsOverManySeeds) {
  for (std::uint64_t seed = 0; seed < 200; ++seed) {
    data::Rng rng(seed);
    const Pose T_ego_lidar = random_pose(rng, 1), T_global_ego_l = random_pose(rng, 500),
               T_global_ego_c = random_pose(rng, 500), T_ego_cam = random_pose(rng, 1);
    const Eigen::Vector3d p_lidar(rng.normal(0, 30), rng.normal(0, 30), rng.normal(0, 3));
    // The devkit's order: sensor -> ego (LiDAR time) -> global -> ego (camera time) -> camera.
    const Eigen::Vector3d p_ego_l = T_ego_lidar * p_lidar, p_global = T_global_ego_l * p_ego_l;
    const Eigen::Vector3d p_ego_c = T_global_ego_c.inverse() * p_global,
                          p_cam = T_ego_cam.inverse() * p_ego_c;
    const Pose T = data::nuscenes_T_cam_lidar(T_ego_lidar, T_global_ego_l, T_global_ego_c, T_ego_cam);
    EXPECT_LT((T * p_lidar - p_cam).norm(), 1e-7) << "seed " << seed;
    EXPECT_LT((T.inverse() * p_cam - p_lidar).norm(), 1e-7) << "seed " << seed;
  }
}

TEST(NuscenesChain, ReadsQuaternionsInTheDevkitsWxyzOrder) {
  // A 90 deg turn about z: [w, x, y, z] = [cos 45, 0, 0, sin 45] maps x onto y.
  auto T = data::nuscenes_pose({1, 2, 3}, {std::sqrt(0.5), 0, 0, std::sqrt(0.5)}, "test");
  ASSERT_TRUE(T.ok());
  EXPECT_LT((*T * Eigen::Vector3d(1, 0, 0) - Eigen::Vector3d(1, 3, 3)).norm(), 1e-12);
  EXPECT_EQ(data::nuscenes_pose({0, 0, 0}, {2, 0, 0, 0}, "rec").error().code, ErrorCode::kInvalidArgument);
}

TEST(NuscenesPcd, ReadsFiveFloatsPerPointAndScalesTheIntensity) {
  const float pts[10] = {1, 2, 3, 255, 7, -4, 5, -6, 51, 31};
  auto c = data::parse_nuscenes_pcd_bin(pts, sizeof pts, "x.pcd.bin");
  ASSERT_TRUE(c.ok());
  ASSERT_EQ(c->size(), 2);
  EXPECT_FLOAT_EQ(c->xyz_m(2, 1), -6.0f);
  EXPECT_FLOAT_EQ(c->intensity[0], 1.0f);
  EXPECT_FLOAT_EQ(c->intensity[1], 0.2f);
  EXPECT_EQ(data::parse_nuscenes_pcd_bin(pts, 16, "x.pcd.bin").error().code, ErrorCode::kInvalidArgument);
  const float bad[5] = {1, NAN, 3, 4, 5};
  EXPECT_EQ(data::parse_nuscenes_pcd_bin(bad, sizeof bad, "x.pcd.bin").error().code,
            ErrorCode::kInvalidArgument);
}

TEST_F(NuscenesLayout, GroundTruthProjectsTheKeyFrameOntoTheRenderedDepth) {
  data::NuscenesOptions o;
  o.sweeps = 1;
  auto ds = data::NuscenesDataset::open(root(), o);
  ASSERT_TRUE(ds.ok()) << ds.error().message;
  ASSERT_EQ(ds->samples().size(), 4u);
  for (const auto& ref : ds->samples()) {
    auto f = ds->load(ref);
    ASSERT_TRUE(f.ok()) << f.error().message;
    EXPECT_EQ(f->image.width, 1600);
    EXPECT_EQ(f->sweeps_used, 1);
    EXPECT_TRUE(f->sweeps_note.empty());
    const auto gt = depth_gt(ref);
    const double right = depth_agreement(*f, f->T_cam_lidar, gt);
    // The control: the same cloud half a metre to the side must agree visibly less.
    const double shifted = depth_agreement(*f, Pose::from_translation({0.5, 0, 0}) * f->T_cam_lidar, gt);
    EXPECT_GT(right, 0.9) << ref.sample_token;
    EXPECT_LT(shifted, right - 0.1) << ref.sample_token;
  }
}

TEST_F(NuscenesLayout, MergedSweepsOfAStaticSceneLieOnItsSurfaces) {
  data::NuscenesOptions o;  // the default: 10 sweeps
  auto ds = data::NuscenesDataset::open(root(), o);
  ASSERT_TRUE(ds.ok()) << ds.error().message;
  data::NuscenesOptions one = o;
  one.sweeps = 1;
  auto ds1 = data::NuscenesDataset::open(root(), one);
  ASSERT_TRUE(ds1.ok());
  for (size_t i = 0; i < ds->samples().size(); ++i) {
    const auto& ref = ds->samples()[i];
    auto merged = ds->load(ref);
    auto key = ds1->load(ds1->samples()[i]);
    ASSERT_TRUE(merged.ok() && key.ok());
    const bool first_of_scene = i % 2 == 0;
    if (first_of_scene) {
      EXPECT_EQ(merged->sweeps_used, 1);
      EXPECT_NE(merged->sweeps_note.find("holds only 0 sweep(s) before"), std::string::npos)
          << merged->sweeps_note;
      continue;
    }
    EXPECT_EQ(merged->sweeps_used, data::kNuscenesDefaultSweeps);
    EXPECT_TRUE(merged->sweeps_note.empty()) << merged->sweeps_note;
    EXPECT_GT(merged->cloud_lidar.size(), 6 * key->cloud_lidar.size());
    // Sweeps merged through the ego poses land where the key frame's camera saw the surfaces (the synthetic
    // sweeps are instantaneous, so no interpolation error is left).
    EXPECT_GT(depth_agreement(*merged, merged->T_cam_lidar, depth_gt(ref)), 0.85) << ref.sample_token;
  }
}

TEST_F(NuscenesLayout, WithoutTheSweepsFolderUsesTheKeyFramesAndSaysSo) {
  const fs::path dir = broken_copy("nosweeps");
  fs::remove_all(dir / "sweeps");
  auto ds = data::NuscenesDataset::open(dir, {});
  ASSERT_TRUE(ds.ok()) << ds.error().message;
  auto f = ds->load(ds->samples()[1]);
  ASSERT_TRUE(f.ok()) << f.error().message;
  // The chain back from the second key frame: 9 sweeps (missing), so only the key frame is merged.
  EXPECT_EQ(f->sweeps_used, 1);
  EXPECT_NE(f->sweeps_note.find("9 sweep file(s) missing"), std::string::npos) << f->sweeps_note;
  fs::remove_all(dir);
}

TEST_F(NuscenesLayout, ErrorsNameTheMissingTableTokenOrFile) {
  auto open_error = [](const fs::path& dir, const data::NuscenesOptions& o = {}) {
    auto ds = data::NuscenesDataset::open(dir, o);
    return ds.ok() ? Error{ErrorCode::kInternal, "opened"} : ds.error();
  };
  {
    data::NuscenesOptions o;
    o.version = "v1.0-trainval";
    const Error e = open_error(root(), o);
    EXPECT_EQ(e.code, ErrorCode::kNotFound);
    EXPECT_NE(e.message.find("v1.0-trainval"), std::string::npos) << e.message;
    o = {};
    o.camera = "CAM_BACK";
    EXPECT_NE(open_error(root(), o).message.find("CAM_BACK"), std::string::npos);
    o = {};
    o.scenes = {"scene-9999"};
    EXPECT_NE(open_error(root(), o).message.find("scene-9999"), std::string::npos);
  }
  {
    const fs::path dir = broken_copy("table");
    fs::remove(dir / "v1.0-mini" / "ego_pose.json");
    const Error e = open_error(dir);
    EXPECT_EQ(e.code, ErrorCode::kNotFound);
    EXPECT_NE(e.message.find("ego_pose"), std::string::npos) << e.message;
    fs::remove_all(dir);
  }
  {
    const fs::path dir = broken_copy("dangling");
    rewrite_table(dir, "sample_data", [](nlohmann::json& j) {
      for (auto& r : j)
        if (r["is_key_frame"].get<bool>()) {
          r["ego_pose_token"] = "deadbeefdeadbeefdeadbeefdeadbeef";
          break;
        }
    });
    const Error e = open_error(dir);
    EXPECT_EQ(e.code, ErrorCode::kInvalidArgument);
    EXPECT_NE(e.message.find("ego_pose token deadbeefdeadbeefdeadbeefdeadbeef points nowhere"),
              std::string::npos)
        << e.message;
    fs::remove_all(dir);
  }
  {
    const fs::path dir = broken_copy("malformed");
    std::ofstream(dir / "v1.0-mini" / "scene.json") << "[{\"token\": \"a\", \"name\": {\"nested\": 1}}]";
    Error e = open_error(dir);
    EXPECT_EQ(e.code, ErrorCode::kInvalidArgument);
    EXPECT_NE(e.message.find("scene.json"), std::string::npos) << e.message;
    std::ofstream(dir / "v1.0-mini" / "scene.json") << "[{\"token\": \"a\",";
    e = open_error(dir);
    EXPECT_EQ(e.code, ErrorCode::kInvalidArgument);
    EXPECT_NE(e.message.find("malformed JSON"), std::string::npos) << e.message;
    fs::remove_all(dir);
  }
  {
    const fs::path dir = broken_copy("file");
    auto ds = data::NuscenesDataset::open(dir, {});
    ASSERT_TRUE(ds.ok());
    fs::remove(ds->samples()[0].image);
    auto f = ds->load(ds->samples()[0]);
    ASSERT_FALSE(f.ok());
    EXPECT_NE(f.error().message.find(ds->samples()[0].image.filename().string()), std::string::npos)
        << f.error().message;
    fs::remove_all(dir);
  }
}

TEST_F(NuscenesLayout, EvaluationSourceGivesTheOracleEverySampleAndIdentityNone) {
  eval::NuscenesSourceOptions o;
  o.root = root();
  o.perturbations = 3;
  o.seed = 5;
  o.prior = eval::PriorSource::kNpy;
  auto source = eval::make_nuscenes_source(o);
  ASSERT_TRUE(source.ok()) << source.error().message;
  ASSERT_EQ((*source)->size(), 12u);
  auto s = (*source)->sample(4);
  ASSERT_TRUE(s.ok()) << s.error().message;
  // The paper's nuScenes input: 1600x900 -> 0.2 -> 320x180 -> centre crop 320x160, 40,960 points.
  EXPECT_EQ(s->input.image.width, 320);
  EXPECT_EQ(s->input.image.height, 160);
  EXPECT_EQ(s->input.prior.width(), 320);
  EXPECT_EQ(s->input.cloud.size(), 40960);
  for (const char* name : {"oracle", "identity"}) {
    eval::GroundTruthTable truth;
    engines::EngineOptions eo;
    eo.ground_truth = truth.lookup();
    auto engine = engines::make_engine(name, eo);
    ASSERT_TRUE(engine.ok());
    auto report = eval::evaluate(**engine, **source, truth, {});
    ASSERT_TRUE(report.ok()) << report.error().message;
    EXPECT_EQ(report->summary.acc_percent, std::string(name) == "oracle" ? 100.0 : 0.0) << name;
    const auto& d = report->records[4].result.diagnostics;
    EXPECT_NE(std::find(d.begin(), d.end(), std::pair<std::string, double>{"sweeps", 10.0}), d.end()) << name;
  }
}
