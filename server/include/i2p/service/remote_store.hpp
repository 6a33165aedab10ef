// The second tier behind the in-process depth cache: a store shared by every replica (Redis), so a depth map
// uploaded through one replica is found by another. Failures never fail a request: the store reports them,
// the cache carries on with its local tier and the depth folder, and the store retries after a back-off.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "i2p/common/result.hpp"
#include "i2p/service/depth_cache.hpp"

namespace i2p::service {

struct RemoteStoreStats {
  std::uint64_t hits = 0, misses = 0, errors = 0, puts = 0;
  bool up = false;  // the last attempted operation reached the store
};

class RemoteStore {
 public:
  virtual ~RemoteStore() = default;
  // nullopt on a miss *or* an error (counted apart in stats()); an entry in a format this build cannot read
  // counts as a miss.
  virtual std::optional<CachedPriorPtr> get(const std::string& key) = 0;
  virtual void put(const std::string& key, const CachedPrior& entry) = 0;
  virtual RemoteStoreStats stats() const = 0;
  virtual std::string describe() const = 0;  // e.g. "redis://10.0.0.5:6379"
};

// `redis://HOST:PORT[/DB]`. Operations time out after `timeout`; after a failure the store is skipped for
// `backoff` (one warning is logged per outage, one info line when it is back). Entries expire after `ttl`
// (0 = never).
Result<std::unique_ptr<RemoteStore>> make_redis_store(const std::string& url,
                                                      std::chrono::milliseconds timeout,
                                                      std::chrono::milliseconds backoff,
                                                      std::chrono::seconds ttl);

// The byte format of an entry in the store: magic "I2PD", version, sizes, then depth and confidence float32.
std::string serialize_prior(const CachedPrior& entry);
std::optional<CachedPrior> deserialize_prior(const std::string& bytes);

}  // namespace i2p::service
