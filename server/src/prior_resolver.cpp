#include "i2p/service/prior_resolver.hpp"

#include <spdlog/spdlog.h>

#include "i2p/api/convert.hpp"
#include "i2p/common/text.hpp"
#include "i2p/service/request_prep.hpp"

namespace i2p::service {

PriorResolver::PriorResolver(PriorSources sources, std::unique_ptr<RemoteStore> remote)
    : sources_(std::move(sources)), cache_(sources_.cache_bytes), remote_(std::move(remote)) {}

std::optional<RemoteStoreStats> PriorResolver::remote_stats() const {
  if (!remote_) return std::nullopt;
  return remote_->stats();
}

// Keys in the shared tier carry the format and the input geometry the prior was prepared for, so replicas
// with other settings never take each other's entries.
std::string PriorResolver::remote_key(const std::string& key) const {
  const auto& s = sources_.protocol;
  return "i2p:v1:" + std::to_string(s.crop_width) + "x" + std::to_string(s.crop_height) + ":" +
         std::to_string(s.image_scale) + ":" + key;
}

bool PriorResolver::is_cached(const v1::RegisterRequest& r, std::string* inline_key) const {
  if (r.depth_case() == v1::RegisterRequest::kDepthPrior) {
    const auto& d = r.depth_prior().depth_m();
    if (!d.has_raw() ||
        !at_input_size(static_cast<int>(d.raw().width()), static_cast<int>(d.raw().height()),
                       sources_.protocol) ||
        !r.depth_prior().confidence().has_raw())
      return false;
    *inline_key = api::content_key(r.depth_prior());
    return cache_.contains(*inline_key);
  }
  return r.depth_case() != v1::RegisterRequest::kDepthKey || cache_.contains(r.depth_key());
}

Result<CachedPriorPtr> PriorResolver::load_from_dir(const std::string& key) const {
  const auto& dir = sources_.depth_dir;
  if (dir.empty())
    return not_found(
        "depth_key '" + key +
        "': not in the depth cache (upload it with PutDepthPrior; this server has no --depth-dir)");
  const auto depth = dir / (key + ".npy");
  const auto conf = dir / (key + ".confidence.npy");
  if (!std::filesystem::exists(depth))
    return not_found("depth_key '" + key + "': not in the depth cache and no " + depth.string());
  if (!std::filesystem::exists(conf))
    return not_found("depth_key '" + key + "': " + depth.string() + " exists but its confidence " +
                     conf.string() + " does not");
  auto prior = data::load_depth_prior_npy(depth, conf, sources_.depth_dir_kind);
  if (!prior) return Error{prior.error().code, "depth_key '" + key + "': " + prior.error().message};
  return cached_prior(std::move(*prior), sources_.protocol, "depth_key '" + key + "'");
}

// A key: the cache, then (on a local miss) the shared tier (another replica may have received the map), then
// the depth folder, whose load is written through to the shared tier.
Result<DepthCache::Lookup> PriorResolver::by_key(const std::string& key) {
  bool shared_hit = false;
  auto got = cache_.get_or_load(key, [&]() -> Result<CachedPriorPtr> {
    if (remote_)
      if (auto shared = remote_->get(remote_key(key));
          shared && (*shared)->prior.width() == sources_.protocol.crop_width &&
          (*shared)->prior.height() == sources_.protocol.crop_height) {
        shared_hit = true;
        return *shared;
      }
    auto loaded = load_from_dir(key);
    if (loaded && remote_) remote_->put(remote_key(key), **loaded);
    return loaded;
  });
  if (got) got->hit = got->hit || shared_hit;  // found decoded in the shared tier: a cache hit as well
  return got;
}

Result<ResolvedPrior> PriorResolver::resolve(const v1::RegisterRequest& r, const std::string& inline_key,
                                             int image_width, int image_height) {
  auto size_error = [&](const std::string& field, long w, long h) {
    return invalid_argument(field + ": the map is " + std::to_string(w) + "x" + std::to_string(h) +
                            " but the image is " + std::to_string(image_width) + "x" +
                            std::to_string(image_height) + " (they must be the same size)");
  };
  std::optional<DepthCache::Lookup> found;
  std::string field;
  if (r.depth_case() == v1::RegisterRequest::kDepthPrior) {
    field = "depth_prior";  // a raw map's size is checked before the lookup, the rest after it
    if (const auto& d = r.depth_prior().depth_m();
        d.has_raw() && (static_cast<int>(d.raw().width()) != image_width ||
                        static_cast<int>(d.raw().height()) != image_height))
      return size_error(field, d.raw().width(), d.raw().height());
    const std::string key = inline_key.empty() ? api::content_key(r.depth_prior()) : inline_key;
    auto got = cache_.get_or_load(key, [&]() -> Result<CachedPriorPtr> {
      // Nothing request-specific here: concurrent requests with the same map share this load (and its error).
      auto p = api::decode_depth_prior(r.depth_prior(), "depth_prior");
      if (!p) return p.error();
      return cached_prior(std::move(*p), sources_.protocol, "depth_prior");
    });
    if (!got) return got.error();
    found = *got;
  } else if (r.depth_case() == v1::RegisterRequest::kDepthKey) {
    if (auto st = check_key(r.depth_key(), "depth_key", sources_.limits); !st) return st.error();
    field = "depth_key '" + r.depth_key() + "'";
    auto got = by_key(r.depth_key());
    if (!got) return got.error();
    found = *got;
  }
  if (!found) return ResolvedPrior{};
  const CachedPrior& e = *found->entry;
  if (e.source_width != image_width || e.source_height != image_height)
    return size_error(field, e.source_width, e.source_height);
  return ResolvedPrior{found->entry, found->hit};
}

Status PriorResolver::put(const v1::PutDepthPriorRequest& req, v1::PutDepthPriorResponse* resp) {
  if (!req.has_prior()) return invalid_argument("prior: missing");
  std::string key = req.key();
  if (key.empty()) {
    key = api::content_key(req.prior());
  } else if (auto st = check_key(key, "key", sources_.limits); !st) {
    return st;
  } else if (key.rfind("h:", 0) == 0) {
    return invalid_argument(
        "key " + excerpt(key) +
        ": keys starting with 'h:' are the server's content hashes (leave key empty to get one)");
  }
  auto p = api::decode_depth_prior(req.prior(), "prior");
  if (!p) return p.error();
  auto cached = cached_prior(std::move(*p), sources_.protocol, "prior");
  if (!cached) return cached.error();
  const CachedPriorPtr& e = *cached;
  const size_t bytes = e->bytes();
  if (!cache_.put(key, e))
    return invalid_argument("prior: " + std::to_string(bytes) + " bytes exceed the whole depth cache (" +
                            std::to_string(cache_.capacity_bytes()) + " bytes, --depth-cache-mb)");
  if (remote_)
    remote_->put(remote_key(key), *e);  // write-through: other replicas find it (a failure only logs)
  resp->set_key(key);
  resp->set_width(static_cast<std::uint32_t>(e->source_width));
  resp->set_height(static_cast<std::uint32_t>(e->source_height));
  resp->set_cached_bytes(bytes);
  spdlog::debug("depth prior '{}' stored ({}x{}, {} bytes)", key, e->source_width, e->source_height, bytes);
  return {};
}

}  // namespace i2p::service
