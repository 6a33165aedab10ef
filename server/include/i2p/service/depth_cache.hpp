// The depth-prior cache: prepared priors (decoded, normalised, resized and cropped to the engine's input)
// under a key, least recently used first out when the byte budget is exceeded. Thread-safe. A key being
// loaded (from the depth folder, or decoded from a request) is loaded once; concurrent lookups of the same
// key wait for that load instead of repeating it.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <list>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <unordered_map>

#include "i2p/common/result.hpp"
#include "i2p/data/depth_prior.hpp"

namespace i2p::service {

struct CachedPrior {
  int source_width = 0, source_height = 0;  // size of the map as uploaded (= the image size it belongs to)
  data::DepthPrior prior;                   // prepared for the engine (input size)
  size_t bytes() const { return (prior.depth_m.size() + prior.confidence.size()) * sizeof(float) + 128; }
};
using CachedPriorPtr = std::shared_ptr<const CachedPrior>;

struct DepthCacheStats {
  std::uint64_t hits = 0, misses = 0, evictions = 0;
  size_t bytes = 0, capacity_bytes = 0, entries = 0;
};

class DepthCache {
 public:
  explicit DepthCache(size_t capacity_bytes);

  struct Lookup {
    CachedPriorPtr entry;
    bool hit = false;  // found without loading
  };
  using Loader = std::function<Result<CachedPriorPtr>()>;

  // A hit returns the entry (and marks it most recently used). A miss runs `load` (once across concurrent
  // callers of the same key; the others wait for it and count as hits) and inserts its result; a failed load
  // inserts nothing and every waiter gets its error. Each call counts one lookup: a hit or a miss.
  Result<Lookup> get_or_load(const std::string& key, const Loader& load);
  // Inserts or replaces; entries larger than the whole capacity are not kept (returns false).
  bool put(const std::string& key, CachedPriorPtr entry);
  bool contains(const std::string& key) const;
  DepthCacheStats stats() const;
  size_t capacity_bytes() const { return capacity_; }

 private:
  struct Slot {
    CachedPriorPtr entry;
    std::list<std::string>::iterator lru;
  };
  struct Loading {
    bool done = false;
    std::optional<Error> error;
    CachedPriorPtr entry;
  };
  bool insert_locked(const std::string& key, CachedPriorPtr entry);

  const size_t capacity_;
  mutable std::mutex mutex_;
  std::condition_variable loaded_;
  std::list<std::string> lru_;  // front = most recently used
  std::unordered_map<std::string, Slot> slots_;
  std::unordered_map<std::string, std::shared_ptr<Loading>> loading_;
  size_t bytes_ = 0;
  std::uint64_t hits_ = 0, misses_ = 0, evictions_ = 0;
};

}  // namespace i2p::service
