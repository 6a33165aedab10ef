// libFuzzer: a serialized PutDepthPriorRequest through the upload as the server runs it (PriorResolver::put:
// the key's checks, decoding, preparation and the cache's bound). A fresh resolver per input.
#include "fuzz_common.hpp"
#include "i2p/service/prior_resolver.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace i2p;
  v1::PutDepthPriorRequest r;
  if (!r.ParseFromArray(data, static_cast<int>(size))) return 0;
  service::PriorResolver priors(
      {i2p_fuzz::protocol(), i2p_fuzz::limits(), 64ull << 20, {}, data::ConfidenceKind::kUniDepthUncertainty},
      nullptr);
  v1::PutDepthPriorResponse response;
  (void)priors.put(r, &response);
  return 0;
}
