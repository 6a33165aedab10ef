// libFuzzer: the DPA-I2P network's configuration text (checkpoints and --model-config files).
#include <string>

#include "fuzz_common.hpp"
#include "i2p/model/config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto config = i2p::model::ModelConfig::parse(std::string(reinterpret_cast<const char*>(data), size));
  if (config) (void)i2p::model::ModelConfig::parse(config->to_text());  // what it writes it reads back
  return 0;
}
