// Shared by the libFuzzer targets: the small protocol they prepare requests with (so a seed request is a few
// kB, not the KITTI protocol's 1.3 MiB) and its limits.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

#include "i2p/api/limits.hpp"
#include "i2p/data/protocol.hpp"

namespace i2p_fuzz {

inline const i2p::data::ProtocolSettings& protocol() {
  static const i2p::data::ProtocolSettings p = [] {
    i2p::data::ProtocolSettings s;
    s.crop_width = 32;
    s.crop_height = 16;
    s.num_points = 256;
    return s;
  }();
  return p;
}

inline const i2p::api::RequestLimits& limits() {
  static const i2p::api::RequestLimits l = i2p::api::request_limits(protocol());
  return l;
}

inline std::span<const std::uint8_t> bytes(const std::uint8_t* data, std::size_t size) {
  return {data, size};
}

}  // namespace i2p_fuzz
