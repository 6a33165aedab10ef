// libFuzzer: the .npy parser (depth and confidence maps from the network and from files).
#include "fuzz_common.hpp"
#include "i2p/data/depth_prior.hpp"
#include "i2p/data/npy.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto array = i2p::data::parse_npy(i2p_fuzz::bytes(data, size), "fuzz.npy");
  if (array) (void)i2p::data::grid_from_npy(*array, "fuzz.npy");
  return 0;
}
