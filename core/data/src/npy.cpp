#include "i2p/data/npy.hpp"

#include <Eigen/Core>
#include <cstring>
#include <fstream>
#include <regex>

namespace i2p::data {

namespace {

std::string header_field(const std::string& header, const std::string& key) {
  // Values of the header dict: 'descr': '<f4', 'fortran_order': False, 'shape': (1, 2, 3), }
  const std::regex re("'" + key + "'\\s*:\\s*('[^']*'|True|False|\\([^)]*\\))");
  std::smatch m;
  if (!std::regex_search(header, m, re)) return {};
  return m[1].str();
}

}  // namespace

Result<NpyArray> parse_npy(std::span<const std::uint8_t> bytes, const std::string& what) {
  static const std::uint8_t kMagic[6] = {0x93, 'N', 'U', 'M', 'P', 'Y'};
  if (bytes.size() < 10 || std::memcmp(bytes.data(), kMagic, 6) != 0)
    return invalid_argument(what + ": not a .npy file (bad magic)");
  const int major = bytes[6];
  size_t header_len = 0, offset = 0;
  if (major == 1) {
    header_len = bytes[8] | (static_cast<size_t>(bytes[9]) << 8);
    offset = 10;
  } else if (major == 2 || major == 3) {
    if (bytes.size() < 12) return invalid_argument(what + ": truncated .npy header");
    header_len = bytes[8] | (static_cast<size_t>(bytes[9]) << 8) | (static_cast<size_t>(bytes[10]) << 16) |
                 (static_cast<size_t>(bytes[11]) << 24);
    offset = 12;
  } else {
    return invalid_argument(what + ": unsupported .npy format version " + std::to_string(major));
  }
  if (offset + header_len > bytes.size()) return invalid_argument(what + ": truncated .npy header");
  const std::string header(reinterpret_cast<const char*>(bytes.data() + offset), header_len);

  NpyArray out;
  std::string descr = header_field(header, "descr");
  if (descr.size() < 2) return invalid_argument(what + ": .npy header has no dtype ('descr')");
  out.dtype = descr.substr(1, descr.size() - 2);
  size_t item = 0;
  if (out.dtype == "<f4") {
    item = 4;
  } else if (out.dtype == "<f2") {
    item = 2;
  } else {
    return invalid_argument(what + ": dtype " + out.dtype + " is not supported (expected float32 '<f4' or float16 '<f2')");
  }
  if (header_field(header, "fortran_order") != "False")
    return invalid_argument(what + ": Fortran-ordered arrays are not supported (save with C order)");
  std::string shape = header_field(header, "shape");
  if (shape.empty()) return invalid_argument(what + ": .npy header has no shape");
  size_t count = 1;
  {
    const std::regex num("\\d+");
    for (auto it = std::sregex_iterator(shape.begin(), shape.end(), num); it != std::sregex_iterator(); ++it) {
      // Each dimension at most 2^20 and at most 2^28 values in all: no overflow below, no absurd allocation.
      if (it->str().size() > 7 || std::stol(it->str()) > (1L << 20))
        return invalid_argument(what + ": shape " + shape + " has a dimension above 1048576");
      out.shape.push_back(std::stol(it->str()));
      count *= static_cast<size_t>(out.shape.back());
      if (count > (size_t{1} << 28)) return invalid_argument(what + ": shape " + shape + " holds more than 2^28 values");
    }
  }
  const size_t data_offset = offset + header_len;
  const size_t need = count * item;
  if (bytes.size() - data_offset < need)
    return invalid_argument(what + ": truncated data (" + std::to_string(bytes.size() - data_offset) + " bytes, " +
                            std::to_string(need) + " expected for shape " + shape + ")");
  out.values.resize(count);
  const std::uint8_t* src = bytes.data() + data_offset;
  if (item == 4) {
    std::memcpy(out.values.data(), src, need);
  } else {
    for (size_t i = 0; i < count; ++i) {
      std::uint16_t h;
      std::memcpy(&h, src + 2 * i, 2);
      out.values[i] = static_cast<float>(Eigen::numext::bit_cast<Eigen::half>(h));
    }
  }
  return out;
}

Result<NpyArray> read_npy(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return not_found(path.string() + ": file not found");
  std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return parse_npy(bytes, path.string());
}

std::vector<std::uint8_t> encode_npy(const std::vector<long>& shape, const std::vector<float>& values) {
  std::string dims;
  for (size_t i = 0; i < shape.size(); ++i) dims += (i > 0 ? ", " : "") + std::to_string(shape[i]);
  if (shape.size() == 1) dims += ",";  // numpy writes a 1-tuple as (n,)
  std::string header = "{'descr': '<f4', 'fortran_order': False, 'shape': (" + dims + "), }";
  // Pad with spaces so that magic + 4 + header + '\n' is a multiple of 64.
  const size_t total = 10 + header.size() + 1;
  header.append((64 - total % 64) % 64, ' ');
  header.push_back('\n');
  std::vector<std::uint8_t> out = {0x93, 'N', 'U', 'M', 'P', 'Y', 1, 0};
  out.push_back(static_cast<std::uint8_t>(header.size() & 0xFF));
  out.push_back(static_cast<std::uint8_t>(header.size() >> 8));
  out.insert(out.end(), header.begin(), header.end());
  const auto* p = reinterpret_cast<const std::uint8_t*>(values.data());
  out.insert(out.end(), p, p + values.size() * sizeof(float));
  return out;
}

Status write_npy(const std::filesystem::path& path, const std::vector<long>& shape, const std::vector<float>& values) {
  const auto bytes = encode_npy(shape, values);
  std::ofstream out(path, std::ios::binary);
  if (!out) return io_error("cannot open " + path.string() + " for writing");
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  if (!out) return io_error("cannot write " + path.string());
  return {};
}

}  // namespace i2p::data
