// libFuzzer: i2p-server's config file (--config: INI/TOML as CLI11 reads it) through the command-line parser
// and the options' validation.
#include <unistd.h>

#include <cstdio>
#include <string>

#include "fuzz_common.hpp"
#include "i2p/service/command_line.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string path = "/tmp/i2p_fuzz_server_config_" + std::to_string(::getpid()) + ".ini";
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return 0;
  std::fwrite(data, 1, size, f);
  std::fclose(f);
  const char* argv[] = {"i2p-server", "--config", path.c_str()};
  (void)i2p::service::parse_server_command_line(3, argv);
  return 0;
}
