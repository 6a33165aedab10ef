// Small helpers shared by the command-line tools.
#pragma once

#include <sstream>
#include <string>
#include <vector>

namespace i2p::tools {

// "a,b,,c" -> {"a", "b", "c"} (empty items dropped).
inline std::vector<std::string> split_csv(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

}  // namespace i2p::tools
