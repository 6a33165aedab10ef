// libFuzzer: the KITTI calibration text readers (object-detection calib/*.txt and odometry calib.txt).
#include <string>

#include "fuzz_common.hpp"
#include "i2p/data/kitti.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  (void)i2p::data::parse_object_calibration(text, "calib.txt");
  (void)i2p::data::parse_odometry_calibration(text, "calib.txt");
  return 0;
}
