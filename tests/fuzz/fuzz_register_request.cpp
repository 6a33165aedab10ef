// libFuzzer: a serialized RegisterRequest through everything the server does before the engine call: parse,
// the string bounds, decoding and checks of every field, the inline prior's decoding and preparation (the
// cache's load), and the protocol's preparation of image and cloud.
#include "fuzz_common.hpp"
#include "i2p/api/convert.hpp"
#include "i2p/service/request_prep.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace i2p;
  v1::RegisterRequest r;
  if (!r.ParseFromArray(data, static_cast<int>(size))) return 0;
  const auto& p = i2p_fuzz::protocol();
  const auto& l = i2p_fuzz::limits();
  if (!api::check_length(r.request_id(), l.max_request_id_chars, "request_id")) return 0;
  if (!api::check_length(r.engine(), l.max_engine_name_chars, "engine")) return 0;
  auto decoded = service::decode_request(r, p, l);
  if (!decoded) return 0;
  service::CachedPriorPtr prior;
  if (r.depth_case() == v1::RegisterRequest::kDepthPrior) {
    (void)api::content_key(r.depth_prior());
    auto decoded_prior = api::decode_depth_prior(r.depth_prior(), "depth_prior");
    if (!decoded_prior) return 0;
    if (decoded_prior->width() != decoded->image.width || decoded_prior->height() != decoded->image.height)
      return 0;
    auto cached = service::cached_prior(std::move(*decoded_prior), p, "depth_prior");
    if (!cached) return 0;
    prior = *cached;
  } else if (r.depth_case() == v1::RegisterRequest::kDepthKey) {
    if (!service::check_key(r.depth_key(), "depth_key", l)) return 0;
  }
  (void)service::prepare_input(std::move(*decoded), prior.get(), p, l, r.request_id());
  return 0;
}
