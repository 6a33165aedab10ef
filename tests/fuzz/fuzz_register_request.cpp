// libFuzzer: a serialized RegisterRequest through everything the server does before the engine call: parse,
// the string bounds, decoding and checks of every field, the prior's resolution as the server runs it
// (PriorResolver: the inline prior's content key, decoding and preparation, a key's checks and the cache),
// and the protocol's preparation of image and cloud. A fresh resolver per input keeps runs independent.
#include "fuzz_common.hpp"
#include "i2p/api/convert.hpp"
#include "i2p/service/prior_resolver.hpp"
#include "i2p/service/request_prep.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace i2p;
  v1::RegisterRequest r;
  if (!r.ParseFromArray(data, static_cast<int>(size))) return 0;
  const auto& p = i2p_fuzz::protocol();
  const auto& l = i2p_fuzz::limits();
  if (!api::check_length(r.request_id(), l.max_request_id_chars, "request_id")) return 0;
  if (!api::check_length(r.engine(), l.max_engine_name_chars, "engine")) return 0;
  service::PriorResolver priors({p, l, 64ull << 20, {}, data::ConfidenceKind::kUniDepthUncertainty}, nullptr);
  std::string inline_key;
  (void)priors.is_cached(r, &inline_key);
  auto decoded = service::decode_request(r, p, l);
  if (!decoded) return 0;
  auto prior = priors.resolve(r, inline_key, decoded->image.width, decoded->image.height);
  if (!prior) return 0;
  (void)service::prepare_input(std::move(*decoded), prior->entry, p, l, r.request_id());
  return 0;
}
