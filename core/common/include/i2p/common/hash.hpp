// Small non-cryptographic hashes of text (seeds derived from request ids and the like).
#pragma once

#include <cstdint>
#include <string_view>

namespace i2p {

// 64-bit FNV-1a of the bytes of `text`.
inline std::uint64_t fnv1a_64(std::string_view text) {
  std::uint64_t h = 0xcbf29ce484222325ull;
  for (unsigned char c : text) h = (h ^ c) * 0x100000001b3ull;
  return h;
}

}  // namespace i2p
