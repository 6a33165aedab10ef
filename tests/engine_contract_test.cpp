// The contract every engine of this build keeps (engine.hpp): one result per input in order, the same results
// whatever the batch and however many threads call it, degenerate input answered not confident with a reason,
// and no exception escaping. One suite over every name make_engine knows: test_geometric_engine runs every
// engine but dpa; test_model (built with the network) runs dpa with a checkpoint of a small untrained network
// written here (engine_contract_dpa_test.cpp defines I2P_CONTRACT_DPA), since the contract does not depend on
// what the weights learned.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <map>
#include <thread>

#include "i2p/data/random.hpp"
#include "i2p/engines/engine.hpp"
#include "i2p/geometry/metrics.hpp"
#include "i2p/synth/generator.hpp"
#if I2P_CONTRACT_DPA
#include "i2p/model/network.hpp"
#endif

using namespace i2p;

namespace {

// Three protocol samples of synthetic scenes, ids "c0".."c2", and their ground truth.
struct Inputs {
  std::vector<data::Sample> samples;
  std::map<std::string, geometry::Pose> truth;
};

const Inputs& inputs() {
  static const Inputs in = [] {
    Inputs out;
    for (std::uint64_t k = 0; k < 3; ++k) {
      const auto f = synth::make_synthetic_frame(data::derive_seed(41, {k}));
      const data::PointCloud cam{f.T_cam_velo.apply(f.cloud_velo.xyz_m), f.cloud_velo.intensity};
      auto frame = data::make_protocol_frame("c" + std::to_string(k), f.image, f.camera, f.prior.prior, cam,
                                             data::ProtocolSettings::kitti());
      auto s = data::make_sample(frame, data::ProtocolSettings::kitti(), data::CropMode::kCentre, k);
      EXPECT_TRUE(s.ok());
      s->input.id = "c" + std::to_string(k);
      out.truth[s->input.id] = s->T_cam_cloud_gt;
      out.samples.push_back(std::move(*s));
    }
    return out;
  }();
  return in;
}

std::vector<const data::RegistrationInput*> pointers(const std::vector<data::Sample>& samples) {
  std::vector<const data::RegistrationInput*> p;
  for (const auto& s : samples) p.push_back(&s.input);
  return p;
}

void expect_same(const engines::RegistrationResult& a, const engines::RegistrationResult& b,
                 const std::string& what) {
  EXPECT_EQ(a.status.ok(), b.status.ok()) << what;
  const auto d = geometry::pose_error(a.T_cam_cloud, b.T_cam_cloud);
#if I2P_CONTRACT_DPA
  // The network's float32 kernels sum a batch in another order than one sample: the same within rounding.
  EXPECT_LT(d.rte_m, 1e-4) << what;
  EXPECT_LT(d.rre_geodesic_deg, 1e-3) << what;
#else
  EXPECT_TRUE(a.T_cam_cloud.is_approx(b.T_cam_cloud, 1e-9))
      << what << ": " << d.rte_m << " m, " << d.rre_geodesic_deg << " deg apart";
#endif
  EXPECT_EQ(a.confident, b.confident) << what;
  EXPECT_EQ(engines::uncertain_reason(a), engines::uncertain_reason(b)) << what;
}

#if I2P_CONTRACT_DPA
// A checkpoint of ModelConfig::small() at a fixed seed, written once per process.
const std::string& small_checkpoint() {
  static const std::string path = [] {
    torch::manual_seed(3);
    model::DpaNet net(model::ModelConfig::small());
    const auto p =
        (std::filesystem::temp_directory_path() / ("i2p_contract_dpa_" + std::to_string(::getpid()) + ".pt"))
            .string();
    EXPECT_TRUE(model::save_checkpoint(net, p, {0, "untrained, engine contract test"}).ok());
    return p;
  }();
  static const bool removed_at_exit = [] {
    std::atexit([] { std::filesystem::remove(small_checkpoint()); });
    return true;
  }();
  (void)removed_at_exit;
  return path;
}
#endif

class EngineContract : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    engines::EngineOptions o;
#if I2P_CONTRACT_DPA
    if (GetParam() == "dpa") o.checkpoint = small_checkpoint();
#endif
    o.ground_truth = [](const std::string& id) -> std::optional<geometry::Pose> {
      auto it = inputs().truth.find(id);
      if (it == inputs().truth.end()) return std::nullopt;
      return it->second;
    };
    auto e = engines::make_engine(GetParam(), o);
    if (!e.ok()) GTEST_SKIP() << GetParam() << " cannot be made here: " << e.error().message;
    engine_ = std::move(*e);
  }
  std::unique_ptr<engines::Engine> engine_;
};

}  // namespace

TEST_P(EngineContract, OneResultPerInputInOrderWhateverTheBatch) {
  const auto batch = pointers(inputs().samples);
  const auto together = engine_->register_batch(batch);
  ASSERT_EQ(together.size(), batch.size());
  for (size_t i = 0; i < batch.size(); ++i) {
    const auto alone = engine_->register_batch({&batch[i], 1});
    ASSERT_EQ(alone.size(), 1u);
    expect_same(together[i], alone.front(),
                GetParam() + ": input " + std::to_string(i) + " batched vs alone");
  }
  std::vector<const data::RegistrationInput*> reversed(batch.rbegin(), batch.rend());
  const auto back = engine_->register_batch(reversed);
  ASSERT_EQ(back.size(), batch.size());
  for (size_t i = 0; i < batch.size(); ++i)
    expect_same(back[batch.size() - 1 - i], together[i], GetParam() + ": reversed batch");
  EXPECT_TRUE(engine_->register_batch({}).empty());
}

TEST_P(EngineContract, ConcurrentCallsGiveTheSequentialResults) {
  const auto batch = pointers(inputs().samples);
  const auto expected = engine_->register_batch(batch);
  std::vector<std::vector<engines::RegistrationResult>> got(4);
  std::vector<std::thread> threads;
  for (size_t t = 0; t < got.size(); ++t)
    threads.emplace_back([&, t] { got[t] = engine_->register_batch({&batch[t % batch.size()], 1}); });
  for (auto& th : threads) th.join();
  for (size_t t = 0; t < got.size(); ++t) {
    ASSERT_EQ(got[t].size(), 1u);
    expect_same(got[t].front(), expected[t % batch.size()], GetParam() + ": thread " + std::to_string(t));
  }
}

// Inputs no engine can register: each is answered (an error or a pose), never confident, never confident
// without a reason, and nothing is thrown.
TEST_P(EngineContract, DegenerateInputIsAnsweredNotConfident) {
  const data::Sample& base = inputs().samples.front();
  std::vector<data::Sample> bad(5, base);
  bad[0].input.cloud.xyz_m = base.input.cloud.xyz_m.leftCols(5);  // five points
  bad[0].input.cloud.intensity.resize(0);
  bad[1].input.cloud.xyz_m.setConstant(3.0f);  // one point many times
  bad[2].input.prior = {};                     // no prior
  bad[3].input.cloud.xyz_m.resize(3, 0);       // no points
  bad[3].input.cloud.intensity.resize(0);
  bad[4].input.cloud.xyz_m.col(0).setConstant(std::numeric_limits<float>::quiet_NaN());  // a NaN among them
  for (auto& s : bad) s.input.id = "bad";  // the oracle knows no truth for it
  std::vector<engines::RegistrationResult> out;
  EXPECT_NO_THROW(out = engine_->register_batch(pointers(bad)));
  ASSERT_EQ(out.size(), bad.size());
  for (size_t i = 0; i < 4; ++i) {
    EXPECT_FALSE(out[i].confident) << GetParam() << ": degenerate input " << i;
    EXPECT_NE(engines::uncertain_reason(out[i]), engines::UncertainReason::kNone);
  }
  // One NaN point among thousands may be skipped; whatever the answer, its pose is finite.
  EXPECT_TRUE(out[4].T_cam_cloud.matrix().allFinite()) << GetParam();
}

std::vector<std::string> engines_here() {
#if I2P_CONTRACT_DPA
  return {"dpa"};
#else
  std::vector<std::string> names;
  for (const auto& n : engines::engine_names())
    if (n != "dpa") names.push_back(n);
  return names;
#endif
}

INSTANTIATE_TEST_SUITE_P(EveryEngine, EngineContract, ::testing::ValuesIn(engines_here()),
                         [](const ::testing::TestParamInfo<std::string>& p) {
                           std::string name = p.param;
                           for (char& c : name)
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           return name;
                         });
