// i2p-server's command line, and the same keys in a config file (--config; INI/TOML as CLI11 reads it:
// `max-batch = 8`), parsed and checked into ServerOptions. No side effects: the program logs and starts.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "i2p/service/server.hpp"

namespace i2p::service {

struct ServerCommandLine {
  ServerOptions options;                        // validated
  std::string metrics_listen = "0.0.0.0:8002";  // Triton's metrics port; Prometheus itself uses 9090
  std::string log_level = "info";
  std::vector<std::string> engines;             // as given (main adds the defaults)
  std::vector<std::string> geometric_settings;  // key=value
  std::string depth_dir_kind = "uncertainty";
  double drain_timeout_s = 30;
};

// config set: run with it. Otherwise exit with exit_code after printing output (--help: 0 and the help text
// for stdout; a bad flag, file or value: non-zero and the reason for stderr).
struct ParsedCommandLine {
  std::optional<ServerCommandLine> config;
  int exit_code = 0;
  std::string output;
};
ParsedCommandLine parse_server_command_line(int argc, const char* const* argv);

}  // namespace i2p::service
