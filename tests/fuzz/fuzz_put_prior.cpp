// libFuzzer: a serialized PutDepthPriorRequest through the upload's checks, decoding and preparation.
#include "fuzz_common.hpp"
#include "i2p/api/convert.hpp"
#include "i2p/service/request_prep.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace i2p;
  v1::PutDepthPriorRequest r;
  if (!r.ParseFromArray(data, static_cast<int>(size))) return 0;
  if (!r.key().empty() && !service::check_key(r.key(), "key", i2p_fuzz::limits())) return 0;
  if (!r.has_prior()) return 0;
  (void)api::content_key(r.prior());
  auto prior = api::decode_depth_prior(r.prior(), "prior");
  if (!prior) return 0;
  (void)service::cached_prior(std::move(*prior), i2p_fuzz::protocol(), "prior");
  return 0;
}
