// Where a request's depth prior comes from: inline in the request (cached under its content hash), or by key
// from the in-process cache, then the tier shared by replicas (Redis), then the depth folder; and the uploads
// of PutDepthPrior, written through to the shared tier. No gRPC types: proto messages in, Results out.
#pragma once

#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include "i2p/api/limits.hpp"
#include "i2p/common/result.hpp"
#include "i2p/data/depth_prior.hpp"
#include "i2p/data/protocol.hpp"
#include "i2p/service/depth_cache.hpp"
#include "i2p/service/remote_store.hpp"
#include "i2p/v1/registration.pb.h"

namespace i2p::service {

struct PriorSources {
  data::ProtocolSettings protocol;  // priors are prepared for this input geometry
  api::RequestLimits limits;
  size_t cache_bytes = 0;           // the in-process cache's byte budget
  std::filesystem::path depth_dir;  // <key>.npy + <key>.confidence.npy; empty = none
  data::ConfidenceKind depth_dir_kind = data::ConfidenceKind::kUniDepthUncertainty;
};

struct ResolvedPrior {
  CachedPriorPtr entry;     // null: the request has no prior
  bool from_cache = false;  // found decoded (in-process cache or the shared tier)
};

class PriorResolver {
 public:
  // `remote` may be null (no shared tier).
  PriorResolver(PriorSources sources, std::unique_ptr<RemoteStore> remote);

  // True when resolving `request`'s prior needs no decoding or load: none, an inline prior at the input size
  // that is cached (its content key is stored in `*inline_key` then), or a cached key.
  bool is_cached(const v1::RegisterRequest& request, std::string* inline_key) const;
  // The request's prior, checked to be the size of its image (image_width x image_height as sent).
  // `inline_key` is the inline prior's content key when already computed (else empty).
  Result<ResolvedPrior> resolve(const v1::RegisterRequest& request, const std::string& inline_key,
                                int image_width, int image_height);
  // PutDepthPrior: decodes, prepares and stores the prior under its key (the content hash when empty).
  Status put(const v1::PutDepthPriorRequest& request, v1::PutDepthPriorResponse* response);

  DepthCacheStats cache_stats() const { return cache_.stats(); }
  std::optional<RemoteStoreStats> remote_stats() const;

 private:
  Result<CachedPriorPtr> load_from_dir(const std::string& key) const;
  Result<DepthCache::Lookup> by_key(const std::string& key);
  std::string remote_key(const std::string& key) const;

  PriorSources sources_;
  mutable DepthCache cache_;
  std::unique_ptr<RemoteStore> remote_;
};

}  // namespace i2p::service
