// Whole files read into memory (configuration, calibration, PEM, token and .npy files named on a command
// line).
#pragma once

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "i2p/common/result.hpp"

namespace i2p {

// The file's bytes, or NOT_FOUND "<what> <path>: cannot be read" (what: the flag or role naming it; may be
// empty) when it is not a readable regular file.
inline Result<std::string> read_file(const std::filesystem::path& path, const std::string& what) {
  std::error_code ec;
  std::ifstream f(path, std::ios::binary);
  if (!f || std::filesystem::is_directory(path, ec))
    return not_found((what.empty() ? "" : what + " ") + path.string() + ": cannot be read");
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

}  // namespace i2p
