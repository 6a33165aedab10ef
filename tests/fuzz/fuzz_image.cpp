// libFuzzer: PNG / JPEG bytes through the header check and OpenCV's decoder, as the data layer (files) and
// the API (image.encoded) take them.
#include "fuzz_common.hpp"
#include "i2p/api/convert.hpp"
#include "i2p/data/image.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace i2p;
  (void)data::peek_image_size(i2p_fuzz::bytes(data, size));
  (void)data::decode_image(i2p_fuzz::bytes(data, size), 1L << 20);
  v1::Image image;
  image.set_encoded(data, size);
  (void)api::decode_image(image, i2p_fuzz::protocol(), i2p_fuzz::limits());
  return 0;
}
