#include "i2p/service/depth_cache.hpp"

namespace i2p::service {

DepthCache::DepthCache(size_t capacity_bytes) : capacity_(capacity_bytes) {}

bool DepthCache::insert_locked(const std::string& key, CachedPriorPtr entry) {
  const size_t b = entry->bytes();
  if (b > capacity_) return false;  // never kept; an existing entry under the key stays
  if (auto it = slots_.find(key); it != slots_.end()) {
    bytes_ -= it->second.entry->bytes();
    lru_.erase(it->second.lru);
    slots_.erase(it);
  }
  while (bytes_ + b > capacity_ && !lru_.empty()) {
    const std::string victim = lru_.back();
    lru_.pop_back();
    auto it = slots_.find(victim);
    bytes_ -= it->second.entry->bytes();
    slots_.erase(it);
    ++evictions_;
  }
  lru_.push_front(key);
  slots_.emplace(key, Slot{std::move(entry), lru_.begin()});
  bytes_ += b;
  return true;
}

bool DepthCache::put(const std::string& key, CachedPriorPtr entry) {
  std::lock_guard lock(mutex_);
  return insert_locked(key, std::move(entry));
}

bool DepthCache::contains(const std::string& key) const {
  std::lock_guard lock(mutex_);
  return slots_.count(key) > 0;
}

Result<DepthCache::Lookup> DepthCache::get_or_load(const std::string& key, const Loader& load) {
  std::unique_lock lock(mutex_);
  if (auto it = slots_.find(key); it != slots_.end()) {
    lru_.splice(lru_.begin(), lru_, it->second.lru);
    ++hits_;
    return Lookup{it->second.entry, true};
  }
  if (auto it = loading_.find(key); it != loading_.end()) {
    // Someone else is loading this key: wait for it and share its result.
    auto state = it->second;
    loaded_.wait(lock, [&] { return state->done; });
    if (state->error) {
      ++misses_;
      return *state->error;
    }
    ++hits_;
    return Lookup{state->entry, true};
  }
  ++misses_;
  auto state = std::make_shared<Loading>();
  loading_.emplace(key, state);
  lock.unlock();
  Result<CachedPriorPtr> loaded = Error{ErrorCode::kInternal, "depth cache: the loader threw"};
  try {
    loaded = load();
  } catch (const std::exception& e) {
    loaded =
        Error{ErrorCode::kInternal, std::string("depth cache: loading '") + key + "' failed: " + e.what()};
  }
  lock.lock();
  state->done = true;
  if (loaded) {
    state->entry = *loaded;
    try {
      insert_locked(key, *loaded);
    } catch (...) {  // out of memory while inserting: the waiters still get the entry
    }
  } else {
    state->error = loaded.error();
  }
  loading_.erase(key);
  loaded_.notify_all();
  if (!loaded) return loaded.error();
  return Lookup{*loaded, false};
}

DepthCacheStats DepthCache::stats() const {
  std::lock_guard lock(mutex_);
  return {hits_, misses_, evictions_, bytes_, capacity_, slots_.size()};
}

}  // namespace i2p::service
