// Helpers shared by the tests: where the shared KITTI frames are, and a skip when they are absent.
#pragma once

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <string>

namespace i2p::test {

// I2P_KITTI_ROOT (environment) overrides the configured ../shared/data/kitti.
inline std::filesystem::path kitti_root() {
  if (const char* env = std::getenv("I2P_KITTI_ROOT")) return env;
  return I2P_KITTI_ROOT;
}

inline bool have_kitti() { return std::filesystem::is_directory(kitti_root() / "training" / "velodyne"); }

}  // namespace i2p::test

#define I2P_REQUIRE_KITTI()                                                                                \
  do {                                                                                                     \
    if (!::i2p::test::have_kitti())                                                                        \
      GTEST_SKIP() << "KITTI frames not found at " << ::i2p::test::kitti_root()                            \
                   << " (expected ../shared/data/kitti/training beside the checkout; set I2P_KITTI_ROOT)"; \
  } while (0)
