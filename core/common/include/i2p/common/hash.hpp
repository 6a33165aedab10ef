// Small non-cryptographic hashes of text (seeds derived from request ids and the like).
#pragma once

#include <cstdint>
#include <string_view>

namespace i2p {

// FNV-1a's 64-bit offset basis and prime.
inline constexpr std::uint64_t kFnv1a64Basis = 0xcbf29ce484222325ull;
inline constexpr std::uint64_t kFnv1a64Prime = 0x100000001b3ull;

// 64-bit FNV-1a of the bytes of `text`, started from `basis` (FNV's own basis unless a caller's seeds must
// stay as they were derived before; see the evaluation's frame seeds).
inline std::uint64_t fnv1a_64(std::string_view text, std::uint64_t basis = kFnv1a64Basis) {
  std::uint64_t h = basis;
  for (unsigned char c : text) h = (h ^ c) * kFnv1a64Prime;
  return h;
}

}  // namespace i2p
