// The service's depth-prior cache: lookups through a real gRPC channel (inline, uploaded and --depth-dir
// priors, their hit and miss counts in the metrics), and the cache alone (LRU eviction within its byte
// budget, one load for concurrent misses of one key).
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <thread>
#include <vector>

#include "i2p/api/convert.hpp"
#include "i2p/data/npy.hpp"
#include "i2p/service/depth_cache.hpp"
#include "service_harness.hpp"

namespace {

using namespace i2p;
using namespace i2p_service_test;
namespace v1 = ::i2p::v1;
using ::testing::HasSubstr;

TEST(Service, DepthCacheCountsHitsAndMissesThatAddUpToLookups) {
  const auto dir = std::filesystem::temp_directory_path() / ("i2p_depth_dir_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const data::DepthPrior& prior = *sample().input.prior;
  const std::vector<long> shape = {prior.height(), prior.width()};
  ASSERT_TRUE(data::write_npy(dir / "disk1.npy", shape, prior.depth_m.values).ok());
  ASSERT_TRUE(data::write_npy(dir / "disk1.confidence.npy", shape, prior.confidence.values).ok());
  service::ServerOptions o;
  o.depth_dir = dir;
  o.depth_dir_kind = data::ConfidenceKind::kNormalizedConfidence;
  Harness h(o);
  v1::RegisterResponse resp;
  // Inline: the first is decoded (miss), the repeat is a hit on its content hash.
  ASSERT_TRUE(h.call(request("c0"), &resp).ok());
  EXPECT_FALSE(resp.depth_from_cache());
  ASSERT_TRUE(h.call(request("c1"), &resp).ok());
  EXPECT_TRUE(resp.depth_from_cache());
  // Uploaded under a key: hits.
  v1::PutDepthPriorRequest put;
  put.set_key("frame-7");
  api::encode_depth_prior(prior, put.mutable_prior());
  v1::PutDepthPriorResponse put_resp;
  {
    grpc::ClientContext ctx;
    ASSERT_TRUE(h.stub->PutDepthPrior(&ctx, put, &put_resp).ok());
  }
  EXPECT_EQ(put_resp.key(), "frame-7");
  EXPECT_EQ(put_resp.width(), 512u);
  auto by_key = request("c2", false);
  by_key.set_depth_key("frame-7");
  ASSERT_TRUE(h.call(by_key, &resp).ok());
  EXPECT_TRUE(resp.depth_from_cache());
  // From --depth-dir: a miss that loads the files, then a hit.
  by_key.set_depth_key("disk1");
  ASSERT_TRUE(h.call(by_key, &resp).ok());
  EXPECT_FALSE(resp.depth_from_cache());
  ASSERT_TRUE(h.call(by_key, &resp).ok());
  EXPECT_TRUE(resp.depth_from_cache());
  // Unknown key: NOT_FOUND (a miss as well).
  by_key.set_depth_key("nowhere");
  const auto nf = h.call(by_key, &resp);
  EXPECT_EQ(nf.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(nf.error_message(), HasSubstr("depth_key 'nowhere'"));

  const auto stats = h.server->cache_stats();
  EXPECT_EQ(stats.hits, 3u);
  EXPECT_EQ(stats.misses, 3u);
  const std::string text = h.metrics->text();
  EXPECT_EQ(metric_value(text, "i2p_depth_cache_lookups_total{result=\"hit\"}"), 3);
  EXPECT_EQ(metric_value(text, "i2p_depth_cache_lookups_total{result=\"miss\"}"), 3);
  EXPECT_GT(metric_value(text, "i2p_depth_cache_bytes"), 0);
  std::filesystem::remove_all(dir);
}

TEST(Service, DepthCacheEvictsLeastRecentlyUsedWithinItsBudget) {
  service::DepthCache cache(3000);
  auto entry = [](int n) {
    auto e = std::make_shared<service::CachedPrior>();
    e->prior.depth_m = data::GridF(n, 1, 1.f);
    e->prior.confidence = data::GridF(n, 1, 1.f);
    return service::CachedPriorPtr(e);
  };
  ASSERT_TRUE(cache.put("a", entry(100)));  // 928 bytes each
  ASSERT_TRUE(cache.put("b", entry(100)));
  ASSERT_TRUE(cache.put("c", entry(100)));
  auto touch = cache.get_or_load("a", [] { return Result<service::CachedPriorPtr>(not_found("x")); });
  ASSERT_TRUE(touch.ok() && touch->hit);
  ASSERT_TRUE(cache.put("d", entry(100)));  // evicts b, the least recently used
  EXPECT_TRUE(cache.contains("a"));
  EXPECT_FALSE(cache.contains("b"));
  EXPECT_EQ(cache.stats().evictions, 1u);
  EXPECT_LE(cache.stats().bytes, 3000u);
  EXPECT_FALSE(cache.put("huge", entry(1000)));  // larger than the whole budget: not kept
}

TEST(Service, ConcurrentMissesOfOneKeyLoadOnce) {
  service::DepthCache cache(1 << 20);
  std::atomic<int> loads{0};
  std::vector<std::thread> threads;
  for (int i = 0; i < 4; ++i)
    threads.emplace_back([&] {
      auto r = cache.get_or_load("k", [&] {
        ++loads;
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
        auto e = std::make_shared<service::CachedPrior>();
        e->prior.depth_m = data::GridF(4, 4, 1.f);
        return Result<service::CachedPriorPtr>(service::CachedPriorPtr(e));
      });
      EXPECT_TRUE(r.ok());
    });
  for (auto& t : threads) t.join();
  EXPECT_EQ(loads.load(), 1);
  EXPECT_EQ(cache.stats().misses, 1u);
  EXPECT_EQ(cache.stats().hits, 3u);
}

}  // namespace
