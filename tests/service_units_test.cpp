// The service's units without gRPC: the admission gates, the response builder and the prior resolver (inline
// priors, keys, the depth folder and a shared tier), each on constructed cases.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <map>
#include <mutex>

#include "i2p/api/convert.hpp"
#include "i2p/data/npy.hpp"
#include "i2p/service/admission.hpp"
#include "i2p/service/metrics.hpp"
#include "i2p/service/prior_resolver.hpp"
#include "i2p/service/request_prep.hpp"
#include "i2p/service/response.hpp"

namespace {

using namespace i2p;
using namespace i2p::service;
using ::testing::HasSubstr;
using ::testing::Not;

TEST(QueueGate, RefusesBeyondItsCapacityAndAdmitsAgainWhenOneLeaves) {
  QueueGate q(2);
  EXPECT_TRUE(q.enter().ok());
  EXPECT_TRUE(q.enter().ok());
  const Status full = q.enter();
  ASSERT_FALSE(full.ok());
  EXPECT_EQ(full.error().code, ErrorCode::kUnavailable);
  EXPECT_THAT(full.error().message, HasSubstr("queue full: 2"));
  EXPECT_EQ(q.depth(), 2);  // the refused one is not counted
  q.leave();
  EXPECT_TRUE(q.enter().ok());
}

TEST(CallerGate, BoundsEachCallerApartAndIsOpenWhenOff) {
  CallerGate g(1);
  EXPECT_TRUE(g.acquire("a").ok());
  const Status again = g.acquire("a");
  ASSERT_FALSE(again.ok());
  EXPECT_EQ(again.error().code, ErrorCode::kResourceExhausted);
  EXPECT_THAT(again.error().message, HasSubstr("caller a has 1 requests in flight"));
  EXPECT_TRUE(g.acquire("b").ok());  // another caller is not affected
  g.release("a");
  EXPECT_TRUE(g.acquire("a").ok());
  CallerGate off(0);
  for (int i = 0; i < 100; ++i) EXPECT_TRUE(off.acquire("a").ok());
  EXPECT_FALSE(off.enabled());
}

TEST(AdmitByDeadline, RefusesOnlyWhenTheQueueAheadOutlastsTheDeadline) {
  WaitEstimator w(1.0);
  EXPECT_TRUE(admit_by_deadline(w, 5, 1, 0.001).ok());  // no estimate yet
  w.observe(0.4, 4);                                    // 0.1 s a request
  EXPECT_TRUE(admit_by_deadline(w, 0, 1, 0.0).ok());    // nothing ahead: always admitted
  EXPECT_TRUE(admit_by_deadline(w, 4, 1, 0.5).ok());    // 0.4 s ahead, 0.5 s left
  const Status late = admit_by_deadline(w, 4, 1, 0.3);
  ASSERT_FALSE(late.ok());
  EXPECT_EQ(late.error().code, ErrorCode::kUnavailable);
  EXPECT_THAT(late.error().message,
              HasSubstr("predicts 400 ms (4 requests ahead at 100.0 ms each on 1 lanes)"));
  EXPECT_TRUE(admit_by_deadline(w, 4, 2, 0.3).ok());  // two lanes halve the wait
}

TEST(Response, CarriesTheResultAndTheServiceFields) {
  engines::RegistrationResult r;
  r.T_cam_cloud = geometry::Pose::from_translation(Eigen::Vector3d(1, 2, 3));
  r.fitness = 0.25;
  r.confident = true;
  r.agreement = 0.9;
  r.iterations = 7;
  r.diagnostics = {{"a", 1.5}, {"b", -2}};
  ResponseContext c;
  c.request_id = "id-1";
  c.engine = "geometric";
  c.batch_size = 3;
  c.depth_from_cache = true;
  c.queue_us = 1, c.decode_us = 2, c.prepare_us = 3, c.compute_us = 4, c.postprocess_us = 5, c.total_us = 15;
  v1::RegisterResponse out;
  out.mutable_error()->set_code(3);  // whatever was there before is cleared
  fill_response(r, c, &out);
  EXPECT_FALSE(out.has_error());
  EXPECT_EQ(out.request_id(), "id-1");
  EXPECT_DOUBLE_EQ(out.t_cam_cloud().translation_m().z(), 3);
  EXPECT_DOUBLE_EQ(out.fitness(), 0.25);
  EXPECT_TRUE(out.confident());
  EXPECT_DOUBLE_EQ(out.agreement(), 0.9);
  EXPECT_EQ(out.iterations(), 7);
  EXPECT_EQ(out.diagnostics().at("b"), -2);
  EXPECT_EQ(out.engine(), "geometric");
  EXPECT_EQ(out.batch_size(), 3u);
  EXPECT_TRUE(out.depth_from_cache());
  EXPECT_EQ(out.timings().total_us(), 15);
  EXPECT_EQ(out.timings().postprocess_us(), 5);
  EXPECT_EQ(out.uncertain_reason(), "");  // confident
  engines::RegistrationResult no_agreement;
  fill_response(no_agreement, c, &out);
  EXPECT_FALSE(out.has_agreement());                   // unset, not 0
  EXPECT_EQ(out.uncertain_reason(), "not_confident");  // no reason given
  engines::RegistrationResult ambiguous;
  ambiguous.reason = engines::UncertainReason::kAmbiguousAlongAxis;
  fill_response(ambiguous, c, &out);
  EXPECT_EQ(out.uncertain_reason(), "ambiguous_along_axis");
  ambiguous.confident = true;  // a reason left on a confident result is not one
  fill_response(ambiguous, c, &out);
  EXPECT_EQ(out.uncertain_reason(), "");
  engines::RegistrationResult failed;
  failed.status = invalid_argument("x");
  fill_response(failed, c, &out);
  EXPECT_EQ(out.uncertain_reason(), "engine_error");
  fill_error_response("id-2", 3, "image: bad", &out);
  EXPECT_EQ(out.request_id(), "id-2");
  EXPECT_EQ(out.error().code(), 3);
  EXPECT_FALSE(out.has_t_cam_cloud());
}

// Not-confident results are counted by engine and reason; confident ones are not; a result without a reason
// is counted as not_confident.
TEST(Metrics, CountsNotConfidentResultsByReason) {
  Metrics m;
  m.result("geometric", false, 0.9, std::nullopt, "ambiguous_along_axis");
  m.result("geometric", false, 0.9, std::nullopt, "ambiguous_along_axis");
  m.result("geometric", false, 0.4, std::nullopt, "prior_disagrees");
  m.result("geometric", true, 0.9, std::nullopt, "");
  m.result("identity", false, std::nullopt, std::nullopt, "");
  const std::string text = m.text();
  EXPECT_THAT(text, HasSubstr("i2p_uncertain_total{engine=\"geometric\",reason=\"ambiguous_along_axis\"} 2"));
  EXPECT_THAT(text, HasSubstr("i2p_uncertain_total{engine=\"geometric\",reason=\"prior_disagrees\"} 1"));
  EXPECT_THAT(text, HasSubstr("i2p_uncertain_total{engine=\"identity\",reason=\"not_confident\"} 1"));
  EXPECT_THAT(text, HasSubstr("i2p_results_total{confident=\"true\",engine=\"geometric\"} 1"));
  EXPECT_THAT(text, Not(HasSubstr("reason=\"\"")));
}

// A depth map of the protocol's input size with some structure (a constant map is refused).
data::DepthPrior test_prior(const data::ProtocolSettings& p, float offset = 0) {
  data::DepthPrior d;
  d.depth_m = data::GridF(p.crop_width, p.crop_height);
  d.confidence = data::GridF(p.crop_width, p.crop_height, 0.8f);
  for (int y = 0; y < p.crop_height; ++y)
    for (int x = 0; x < p.crop_width; ++x)
      d.depth_m.at(x, y) = 5.0f + offset + 0.01f * static_cast<float>(x + y);
  return d;
}

PriorSources sources(std::filesystem::path dir = {}) {
  PriorSources s;
  s.protocol = data::ProtocolSettings::kitti();
  s.limits = api::request_limits(s.protocol);
  s.cache_bytes = 64ull << 20;
  s.depth_dir = std::move(dir);
  return s;
}

// A shared tier in memory, as two replicas would see one Redis.
class MemoryStore final : public RemoteStore {
 public:
  std::optional<CachedPriorPtr> get(const std::string& key) override {
    std::lock_guard lock(mutex_);
    const auto it = entries_.find(key);
    if (it == entries_.end()) {
      ++stats_.misses;
      return std::nullopt;
    }
    ++stats_.hits;
    return it->second;
  }
  void put(const std::string& key, const CachedPrior& entry) override {
    std::lock_guard lock(mutex_);
    entries_[key] = std::make_shared<const CachedPrior>(entry);
    ++stats_.puts;
  }
  RemoteStoreStats stats() const override {
    std::lock_guard lock(mutex_);
    return stats_;
  }
  std::string describe() const override { return "memory"; }
  std::map<std::string, CachedPriorPtr> entries_;
  RemoteStoreStats stats_;
  mutable std::mutex mutex_;
};

TEST(PriorResolver, AnInlinePriorIsDecodedOnceThenCachedUnderItsContent) {
  PriorResolver r(sources(), nullptr);
  const auto s = sources();
  v1::RegisterRequest req;
  api::encode_depth_prior(test_prior(s.protocol), req.mutable_depth_prior());
  std::string key;
  EXPECT_FALSE(r.is_cached(req, &key));
  EXPECT_THAT(key, HasSubstr("h:"));
  auto first = r.resolve(req, key, s.protocol.crop_width, s.protocol.crop_height);
  ASSERT_TRUE(first.ok()) << first.error().message;
  EXPECT_FALSE(first->from_cache);
  ASSERT_TRUE(first->entry);
  EXPECT_EQ(first->entry->prior.width(), s.protocol.crop_width);
  EXPECT_TRUE(r.is_cached(req, &key));
  auto second = r.resolve(req, "", s.protocol.crop_width, s.protocol.crop_height);  // the key recomputed
  ASSERT_TRUE(second.ok());
  EXPECT_TRUE(second->from_cache);
  EXPECT_EQ(second->entry, first->entry);
  auto wrong = r.resolve(req, key, s.protocol.crop_width + 2, s.protocol.crop_height);
  ASSERT_FALSE(wrong.ok());
  EXPECT_THAT(wrong.error().message, HasSubstr("depth_prior: the map is"));
  v1::RegisterRequest none;
  EXPECT_TRUE(r.is_cached(none, &key));
  auto nothing = r.resolve(none, "", 10, 10);
  ASSERT_TRUE(nothing.ok());
  EXPECT_FALSE(nothing->entry);
}

// The engine's input shares the cached map (no copy of 2 x W x H floats per request), and keeps it alive
// after the cache has let it go.
TEST(PriorResolver, ARequestSharesTheCachedMapAndOutlivesItsEviction) {
  const auto s = sources();
  auto entry = cached_prior(test_prior(s.protocol), s.protocol, "depth_prior");
  ASSERT_TRUE(entry.ok()) << entry.error().message;
  DecodedRequest d;
  d.image = {
      s.protocol.crop_width, s.protocol.crop_height,
      std::vector<std::uint8_t>(static_cast<size_t>(s.protocol.crop_width * s.protocol.crop_height * 3))};
  d.camera = {300,
              300,
              s.protocol.crop_width / 2.0,
              s.protocol.crop_height / 2.0,
              s.protocol.crop_width,
              s.protocol.crop_height};
  d.cloud.xyz_m = Eigen::Matrix3Xf::Random(3, s.protocol.num_points) * 20.0f;
  CachedPriorPtr held = *entry;
  auto in = prepare_input(std::move(d), held, s.protocol, s.limits, "shared");
  ASSERT_TRUE(in.ok()) << in.error().message;
  EXPECT_EQ(&in->prior.get(), &held->prior);
  const float first = held->prior.depth_m.values[7];
  held.reset();  // the cache's reference gone
  entry = Error{ErrorCode::kInternal, "released"};
  EXPECT_EQ(in->prior->depth_m.values[7], first);
  EXPECT_EQ(in->prior.width(), s.protocol.crop_width);
}

TEST(PriorResolver, KeysComeFromUploadsTheFolderOrTheSharedTier) {
  const auto s = sources();
  const auto dir = std::filesystem::temp_directory_path() / ("i2p-resolver-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  auto prior = test_prior(s.protocol, 1.0f);
  const std::vector<long> shape{s.protocol.crop_height, s.protocol.crop_width};
  ASSERT_TRUE(data::write_npy(dir / "frame1.npy", shape, prior.depth_m.values).ok());
  ASSERT_TRUE(
      data::write_npy(dir / "frame1.confidence.npy", shape, std::vector<float>(prior.depth_m.size(), 1.0f))
          .ok());
  ASSERT_TRUE(data::write_npy(dir / "lonely.npy", shape, prior.depth_m.values).ok());

  auto shared = std::make_unique<MemoryStore>();
  MemoryStore* store = shared.get();
  PriorResolver a(sources(dir), std::move(shared));
  v1::RegisterRequest req;
  req.set_depth_key("frame1");
  std::string unused;
  EXPECT_FALSE(a.is_cached(req, &unused));
  auto loaded = a.resolve(req, "", s.protocol.crop_width, s.protocol.crop_height);
  ASSERT_TRUE(loaded.ok()) << loaded.error().message;
  EXPECT_FALSE(loaded->from_cache);    // read from the folder
  EXPECT_EQ(store->stats().puts, 1u);  // and written through
  EXPECT_TRUE(a.is_cached(req, &unused));

  req.set_depth_key("lonely");
  auto half = a.resolve(req, "", s.protocol.crop_width, s.protocol.crop_height);
  ASSERT_FALSE(half.ok());
  EXPECT_THAT(half.error().message, HasSubstr("exists but its confidence"));
  req.set_depth_key("../etc/passwd");
  auto bad = a.resolve(req, "", s.protocol.crop_width, s.protocol.crop_height);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().code, ErrorCode::kInvalidArgument);

  // An upload through one replica is found decoded by another (no folder there).
  v1::PutDepthPriorRequest put;
  put.set_key("uploaded");
  api::encode_depth_prior(test_prior(s.protocol, 2.0f), put.mutable_prior());
  v1::PutDepthPriorResponse put_resp;
  ASSERT_TRUE(a.put(put, &put_resp).ok());
  EXPECT_EQ(put_resp.key(), "uploaded");
  EXPECT_EQ(put_resp.width(), static_cast<std::uint32_t>(s.protocol.crop_width));
  std::unique_ptr<RemoteStore> view = std::make_unique<MemoryStore>();
  static_cast<MemoryStore*>(view.get())->entries_ = store->entries_;
  PriorResolver b(sources(), std::move(view));
  req.set_depth_key("uploaded");
  auto from_shared = b.resolve(req, "", s.protocol.crop_width, s.protocol.crop_height);
  ASSERT_TRUE(from_shared.ok()) << from_shared.error().message;
  EXPECT_TRUE(from_shared->from_cache);
  EXPECT_EQ(b.remote_stats()->hits, 1u);
  req.set_depth_key("absent");
  auto absent = b.resolve(req, "", s.protocol.crop_width, s.protocol.crop_height);
  ASSERT_FALSE(absent.ok());
  EXPECT_EQ(absent.error().code, ErrorCode::kNotFound);
  EXPECT_THAT(absent.error().message, HasSubstr("upload it with PutDepthPrior"));

  put.set_key("h:forged");
  EXPECT_THAT(a.put(put, &put_resp).error().message, HasSubstr("content hashes"));
  put.clear_prior();
  EXPECT_THAT(a.put(put, &put_resp).error().message, HasSubstr("prior: missing"));
  std::filesystem::remove_all(dir);
}

}  // namespace
