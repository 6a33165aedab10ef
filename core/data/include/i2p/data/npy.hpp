// NumPy .npy files (format versions 1.0-3.0): the exchange format of UniDepthV2 outputs.
// Reading accepts little-endian float32 ('<f4') and float16 ('<f2') in C order; values come back as float.
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "i2p/common/result.hpp"

namespace i2p::data {

struct NpyArray {
  std::string dtype;          // as stored: "<f4" or "<f2"
  std::vector<long> shape;    // as stored
  std::vector<float> values;  // C order, converted to float32
};

// Bounds checked before anything is allocated: the header dict's length (numpy's own max_header_size for
// np.load), each dimension, and the number of values; the data must be present in full.
inline constexpr size_t kMaxNpyHeaderBytes = 10000;
inline constexpr long kMaxNpyDimension = 1L << 20;
inline constexpr size_t kMaxNpyValues = size_t{1} << 28;

// `what` names the field or file in error messages (e.g. "depth.npy"). The header is scanned in one pass
// without recursion; bytes from it are never repeated whole in a message.
Result<NpyArray> parse_npy(std::span<const std::uint8_t> bytes, const std::string& what);
Result<NpyArray> read_npy(const std::filesystem::path& path);
// Writes float32 '<f4', C order.
Status write_npy(const std::filesystem::path& path, const std::vector<long>& shape,
                 const std::vector<float>& values);
std::vector<std::uint8_t> encode_npy(const std::vector<long>& shape, const std::vector<float>& values);

}  // namespace i2p::data
