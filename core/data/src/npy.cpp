#include "i2p/data/npy.hpp"

#include <Eigen/Core>
#include <cstring>
#include <fstream>
#include <optional>
#include <string_view>

#include "i2p/common/text.hpp"

namespace i2p::data {

namespace {

// The header dict numpy writes: {'descr': '<f4', 'fortran_order': False, 'shape': (375, 1242), }
// Scanned left to right in one pass (no recursion, no regular expression): every loop advances `pos`.
struct NpyHeader {
  std::string descr;
  std::optional<bool> fortran_order;
  std::optional<std::vector<long>> shape;
};

class HeaderScanner {
 public:
  explicit HeaderScanner(std::string_view text) : s_(text) {}

  Result<NpyHeader> parse(const std::string& what) {
    what_ = what;
    NpyHeader h;
    skip_space();
    if (!take('{')) return fail("does not start with '{'");
    for (;;) {
      skip_space();
      if (take('}')) break;
      auto key = quoted();
      if (!key) return key.error();
      skip_space();
      if (!take(':')) return fail("expected ':' after key " + excerpt(*key, 40));
      skip_space();
      if (*key == "descr") {
        auto v = quoted();
        if (!v) return v.error();
        h.descr = *v;
      } else if (*key == "fortran_order") {
        if (word("True")) {
          h.fortran_order = true;
        } else if (word("False")) {
          h.fortran_order = false;
        } else {
          return fail("'fortran_order' must be True or False");
        }
      } else if (*key == "shape") {
        auto v = tuple();
        if (!v) return v.error();
        h.shape = std::move(*v);
      } else {
        return fail("unexpected key " + excerpt(*key, 40) + " (expected 'descr', 'fortran_order', 'shape')");
      }
      skip_space();
      if (take(',')) continue;
      skip_space();
      if (take('}')) break;
      return fail("expected ',' or '}' at byte " + std::to_string(pos_));
    }
    if (h.descr.empty()) return fail("has no dtype ('descr')");
    if (!h.fortran_order) return fail("has no 'fortran_order'");
    if (!h.shape) return fail("has no 'shape'");
    return h;
  }

 private:
  static constexpr size_t kMaxToken = 32;  // longest key or dtype string accepted
  static constexpr size_t kMaxDims = 8;

  Error fail(const std::string& why) const { return invalid_argument(what_ + ": .npy header " + why); }
  void skip_space() {
    while (pos_ < s_.size() && (s_[pos_] == ' ' || s_[pos_] == '\t' || s_[pos_] == '\n' || s_[pos_] == '\r'))
      ++pos_;
  }
  bool take(char c) {
    if (pos_ < s_.size() && s_[pos_] == c) {
      ++pos_;
      return true;
    }
    return false;
  }
  bool word(std::string_view w) {
    if (s_.substr(pos_, w.size()) != w) return false;
    pos_ += w.size();
    return true;
  }
  Result<std::string> quoted() {
    if (pos_ >= s_.size() || (s_[pos_] != '\'' && s_[pos_] != '"'))
      return fail("expected a quoted string at byte " + std::to_string(pos_));
    const char q = s_[pos_++];
    const size_t end = s_.find(q, pos_);
    if (end == std::string_view::npos) return fail("has an unterminated string");
    if (end - pos_ > kMaxToken)
      return fail("has a string of " + std::to_string(end - pos_) + " characters (at most " +
                  std::to_string(kMaxToken) + ")");
    std::string out(s_.substr(pos_, end - pos_));
    pos_ = end + 1;
    return out;
  }
  // (d0, d1, ...) of non-negative integers, each at most 2^20; () and a trailing comma as Python writes them.
  Result<std::vector<long>> tuple() {
    if (!take('(')) return fail("'shape' must be a tuple such as (375, 1242)");
    std::vector<long> dims;
    for (;;) {
      skip_space();
      if (take(')')) break;
      if (pos_ < s_.size() && s_[pos_] == '-') return fail("'shape' has a negative dimension");
      const size_t start = pos_;
      while (pos_ < s_.size() && s_[pos_] >= '0' && s_[pos_] <= '9' && pos_ - start <= 7) ++pos_;
      if (pos_ == start) return fail("'shape' must hold non-negative integers");
      if (pos_ - start > 7 || std::stol(std::string(s_.substr(start, pos_ - start))) > kMaxNpyDimension)
        return fail("'shape' has a dimension above " + std::to_string(kMaxNpyDimension));
      if (dims.size() == kMaxDims)
        return fail("'shape' has more than " + std::to_string(kMaxDims) + " dimensions");
      dims.push_back(std::stol(std::string(s_.substr(start, pos_ - start))));
      take('L');  // Python 2 numpy wrote longs as 375L
      skip_space();
      if (take(',')) continue;
      skip_space();
      if (take(')')) break;
      return fail("'shape' is not a tuple of integers");
    }
    return dims;
  }

  std::string_view s_;
  size_t pos_ = 0;
  std::string what_;
};

std::string shape_text(const std::vector<long>& shape) {
  std::string s = "(";
  for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + (shape.size() == 1 ? ",)" : ")");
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
  if (header_len > kMaxNpyHeaderBytes)
    return invalid_argument(what + ": .npy header of " + std::to_string(header_len) + " bytes (at most " +
                            std::to_string(kMaxNpyHeaderBytes) + ")");
  if (offset + header_len > bytes.size()) return invalid_argument(what + ": truncated .npy header");
  const std::string_view header_text(reinterpret_cast<const char*>(bytes.data() + offset), header_len);
  auto header = HeaderScanner(header_text).parse(what);
  if (!header) return header.error();

  NpyArray out;
  out.dtype = header->descr;
  size_t item = 0;
  if (out.dtype == "<f4") {
    item = 4;
  } else if (out.dtype == "<f2") {
    item = 2;
  } else {
    return invalid_argument(what + ": dtype " + excerpt(out.dtype, 40) +
                            " is not supported (expected float32 '<f4' or float16 '<f2')");
  }
  if (*header->fortran_order)
    return invalid_argument(what + ": Fortran-ordered arrays are not supported (save with C order)");
  out.shape = std::move(*header->shape);
  const std::string shape = shape_text(out.shape);
  size_t count = 1;
  for (long d : out.shape) {
    // Each dimension is at most 2^20 (checked by the scanner): no overflow below, no absurd allocation.
    count *= static_cast<size_t>(d);
    if (count > kMaxNpyValues)
      return invalid_argument(what + ": shape " + shape + " holds more than " +
                              std::to_string(kMaxNpyValues) + " values");
  }
  const size_t data_offset = offset + header_len;
  const size_t need = count * item;
  if (bytes.size() - data_offset < need)
    return invalid_argument(what + ": truncated data (" + std::to_string(bytes.size() - data_offset) +
                            " bytes, " + std::to_string(need) + " expected for shape " + shape + ")");
  out.values.resize(count);
  const std::uint8_t* src = bytes.data() + data_offset;
  if (count == 0) return out;  // a zero dimension: no values (and no copy from an empty vector's null data)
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

Status write_npy(const std::filesystem::path& path, const std::vector<long>& shape,
                 const std::vector<float>& values) {
  const auto bytes = encode_npy(shape, values);
  std::ofstream out(path, std::ios::binary);
  if (!out) return io_error("cannot open " + path.string() + " for writing");
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  if (!out) return io_error("cannot write " + path.string());
  return {};
}

}  // namespace i2p::data
