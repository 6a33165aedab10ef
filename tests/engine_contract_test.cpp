// The contract every engine of this build keeps (engine.hpp): one result per input in order, the same results
// whatever the batch and however many threads call it, degenerate input answered not confident with a reason,
// and no exception escaping. One suite, instantiated for every name make_engine knows.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <map>
#include <thread>

#include "i2p/data/random.hpp"
#include "i2p/engines/engine.hpp"
#include "i2p/synth/generator.hpp"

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
  EXPECT_TRUE(a.T_cam_cloud.is_approx(b.T_cam_cloud, 1e-9)) << what;
  EXPECT_EQ(a.confident, b.confident) << what;
  EXPECT_EQ(engines::uncertain_reason(a), engines::uncertain_reason(b)) << what;
}

class EngineContract : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    engines::EngineOptions o;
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

INSTANTIATE_TEST_SUITE_P(EveryEngine, EngineContract, ::testing::ValuesIn(engines::engine_names()),
                         [](const ::testing::TestParamInfo<std::string>& p) {
                           std::string name = p.param;
                           for (char& c : name)
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           return name;
                         });
