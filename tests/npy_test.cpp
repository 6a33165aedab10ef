#include "i2p/data/npy.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "i2p/data/depth_prior.hpp"
#include "i2p/data/image.hpp"

using namespace i2p::data;

namespace {

// A .npy byte string written the way numpy does, with a free-form header dict.
std::vector<std::uint8_t> npy_bytes(const std::string& dict, const void* data, size_t bytes) {
  std::string header = dict;
  const size_t total = 10 + header.size() + 1;
  header.append((64 - total % 64) % 64, ' ');
  header.push_back('\n');
  std::string buf = "\x93NUMPY";
  buf += static_cast<char>(1);
  buf += static_cast<char>(0);
  buf += static_cast<char>(header.size());
  buf += static_cast<char>(0);
  buf += header;
  buf.append(static_cast<const char*>(data), bytes);
  return std::vector<std::uint8_t>(buf.begin(), buf.end());
}

// The same in format 2.0 (a 4-byte header length), for headers beyond 64 kB.
std::vector<std::uint8_t> npy_v2_bytes(const std::string& dict) {
  std::string buf = "\x93NUMPY";
  buf += static_cast<char>(2);
  buf += static_cast<char>(0);
  const std::uint32_t n = static_cast<std::uint32_t>(dict.size());
  for (int i = 0; i < 4; ++i) buf += static_cast<char>((n >> (8 * i)) & 0xff);
  buf += dict;
  return std::vector<std::uint8_t>(buf.begin(), buf.end());
}

std::string error_of(const std::vector<std::uint8_t>& bytes) {
  auto r = parse_npy(bytes, "depth.npy");
  return r.ok() ? std::string("OK") : r.error().message;
}

}  // namespace

TEST(Npy, Float32RoundTripAllShapes) {
  const std::vector<float> v = {0.5f, 1.5f, 2.5f, 3.5f, 4.5f, 5.5f};
  for (const std::vector<long>& shape : {std::vector<long>{2, 3}, {1, 2, 3}, {1, 1, 2, 3}}) {
    const auto bytes = encode_npy(shape, v);
    EXPECT_EQ(bytes.size() % 64, (v.size() * 4) % 64);  // header padded to 64 bytes, as numpy does
    auto a = parse_npy(bytes, "x");
    ASSERT_TRUE(a.ok()) << a.error().message;
    EXPECT_EQ(a->shape, shape);
    EXPECT_EQ(a->values, v);
    auto g = grid_from_npy(*a, "x");
    ASSERT_TRUE(g.ok());
    EXPECT_EQ(g->width, 3);
    EXPECT_EQ(g->height, 2);
    EXPECT_FLOAT_EQ(g->at(2, 1), 5.5f);
  }
}

TEST(Npy, Float16IsConverted) {
  // IEEE half: 1.0 = 0x3C00, 1.5 = 0x3E00, -2.0 = 0xC000, 65504 = 0x7BFF.
  const std::uint16_t h[4] = {0x3C00, 0x3E00, 0xC000, 0x7BFF};
  auto a =
      parse_npy(npy_bytes("{'descr': '<f2', 'fortran_order': False, 'shape': (1, 4), }", h, sizeof h), "d");
  ASSERT_TRUE(a.ok()) << a.error().message;
  EXPECT_EQ(a->dtype, "<f2");
  EXPECT_EQ(a->values, (std::vector<float>{1.0f, 1.5f, -2.0f, 65504.0f}));
}

TEST(Npy, ClearErrors) {
  const double d[2] = {1, 2};
  const float f[2] = {1, 2};
  EXPECT_NE(error_of(npy_bytes("{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }", d, sizeof d))
                .find("dtype '<f8'"),
            std::string::npos);
  EXPECT_NE(error_of(npy_bytes("{'descr': '<f4', 'fortran_order': True, 'shape': (2,), }", f, sizeof f))
                .find("Fortran"),
            std::string::npos);
  EXPECT_NE(error_of(npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (4,), }", f, sizeof f))
                .find("truncated"),
            std::string::npos);
  std::vector<std::uint8_t> nope(16, 0);
  nope[0] = 'N';
  EXPECT_NE(error_of(nope).find("bad magic"), std::string::npos);
  auto ok = encode_npy({2}, {1, 2});
  ok.resize(20);
  EXPECT_NE(error_of(ok).find("truncated"), std::string::npos);
  EXPECT_NE(error_of(npy_bytes("{'descr': '>f4', 'fortran_order': False, 'shape': (2,), }", f, sizeof f))
                .find("dtype"),
            std::string::npos);
  // Wrong shapes for a depth map.
  auto three = parse_npy(encode_npy({2, 1, 3}, std::vector<float>(6, 1)), "c.npy");
  ASSERT_TRUE(three.ok());
  auto g = grid_from_npy(*three, "c.npy");
  ASSERT_FALSE(g.ok());
  EXPECT_NE(g.error().message.find("c.npy: shape (2, 1, 3)"), std::string::npos);
}

TEST(Npy, FilesAndMissingFile) {
  const auto dir = std::filesystem::temp_directory_path() / "i2p_npy_test";
  std::filesystem::create_directories(dir);
  ASSERT_TRUE(write_npy(dir / "a.npy", {2, 2}, {1, 2, 3, 4}).ok());
  auto a = read_npy(dir / "a.npy");
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(a->values.back(), 4.0f);
  auto missing = read_npy(dir / "missing.npy");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.error().code, i2p::ErrorCode::kNotFound);
  std::filesystem::remove_all(dir);
}

// The headers that once overflowed the stack of a regex-based parser, and their neighbours: each is refused
// with a message naming the problem, and no message repeats more than a bounded excerpt of the header.
TEST(Npy, HostileHeadersAreRefusedWithBoundedMessages) {
  const float f[2] = {1, 2};
  const std::string big_descr =
      "{'descr': '" + std::string(30000, 'f') + "', 'fortran_order': False, 'shape': (2,), }";
  const std::string big_shape =
      "{'descr': '<f4', 'fortran_order': False, 'shape': (" + std::string(60000, '1') + "), }";
  std::string many_dims = "{'descr': '<f4', 'fortran_order': False, 'shape': (";
  for (int i = 0; i < 2000; ++i) many_dims += "1, ";
  many_dims += "), }";
  const std::string mid_descr =
      "{'descr': '" + std::string(5000, 'x') + "', 'fortran_order': False, 'shape': (2,), }";
  struct Case {
    std::vector<std::uint8_t> bytes;
    std::string message;
  };
  const std::vector<Case> cases = {
      {npy_v2_bytes(big_descr), "bytes (at most 10000)"},
      {npy_v2_bytes(big_shape), "bytes (at most 10000)"},
      {npy_v2_bytes(many_dims), "more than 8 dimensions"},
      {npy_v2_bytes(mid_descr), "a string of 5000 characters"},
      {npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (-375, 1242), }", f, sizeof f),
       "negative dimension"},
      {npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (12345678, 2), }", f, sizeof f),
       "dimension above 1048576"},
      {npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': ((2,), 1), }", f, sizeof f),
       "non-negative integers"},
      {npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (2,), ", f, sizeof f),
       "expected a quoted string"},
      {npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (2,", f, sizeof f),
       "must hold non-negative integers"},
      {npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (2 3), }", f, sizeof f),
       "not a tuple of integers"},
      {npy_bytes("{'descr': '<f4', 'shape': (2,), }", f, sizeof f), "no 'fortran_order'"},
      {npy_bytes("{'descr': '<f4', 'fortran_order': Maybe, 'shape': (2,), }", f, sizeof f), "True or False"},
      {npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (2,), 'extra': 1}", f, sizeof f),
       "unexpected key"},
      {npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (1024, 1024, 1024), }", f, sizeof f),
       "holds more than 268435456 values"},
      {npy_bytes("{'descr': '<f4, 'fortran_order': False, 'shape': (2,), }", f, sizeof f), "npy header"},
  };
  for (const auto& c : cases) {
    const std::string m = error_of(c.bytes);
    EXPECT_NE(m.find(c.message), std::string::npos) << m.substr(0, 300);
    EXPECT_LT(m.size(), 400u) << m.substr(0, 300);
  }
  // A zero dimension (found by fuzz_npy: the copy of no values passed a null pointer to memcpy, undefined
  // behaviour that UBSan reports): no values; a depth map of it is refused.
  auto empty = parse_npy(npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (0, 3), }", f, 0), "d");
  ASSERT_TRUE(empty.ok()) << empty.error().message;
  EXPECT_TRUE(empty->values.empty());
  EXPECT_FALSE(grid_from_npy(*empty, "d").ok());
  auto empty16 =
      parse_npy(npy_bytes("{'descr': '<f2', 'fortran_order': False, 'shape': (3, 0), }", f, 0), "d");
  ASSERT_TRUE(empty16.ok());
  // Python 2's long suffix and an empty tuple (a scalar) are what numpy can write.
  auto l =
      parse_npy(npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (1L, 2L), }", f, sizeof f), "d");
  ASSERT_TRUE(l.ok()) << l.error().message;
  EXPECT_EQ(l->shape, (std::vector<long>{1, 2}));
  auto scalar =
      parse_npy(npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (), }", f, sizeof f), "d");
  ASSERT_TRUE(scalar.ok()) << scalar.error().message;
  EXPECT_EQ(scalar->values.size(), 1u);
}

// Property: any corruption of a valid file's header or size (a random byte changed, inserted, or the file
// cut) is either parsed into an array whose values fit the bytes present, or refused; never a crash.
TEST(Npy, CorruptedFilesAreParsedOrRefusedNeverCrash) {
  const auto good = encode_npy({4, 8}, std::vector<float>(32, 1.5f));
  std::uint64_t state = 12345;
  auto next = [&] {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    return static_cast<size_t>(state >> 33);
  };
  int parsed = 0, refused = 0;
  for (int trial = 0; trial < 5000; ++trial) {
    auto bytes = good;
    const int edits = 1 + static_cast<int>(next() % 4);
    for (int e = 0; e < edits; ++e) {
      const size_t at = next() % std::min<size_t>(128, bytes.size());  // the header's region
      switch (next() % 3) {
        case 0:
          bytes[at] = static_cast<std::uint8_t>(next());
          break;
        case 1:
          bytes.insert(bytes.begin() + static_cast<long>(at), static_cast<std::uint8_t>(next()));
          break;
        default:
          bytes.resize(std::max<size_t>(at, 1));
          break;
      }
    }
    auto r = parse_npy(bytes, "d");
    if (r.ok()) {
      ++parsed;
      size_t count = 1;
      for (long d : r->shape) count *= static_cast<size_t>(d);
      EXPECT_EQ(r->values.size(), count);
      EXPECT_LE(count * (r->dtype == "<f2" ? 2 : 4), bytes.size());
    } else {
      ++refused;
      EXPECT_LT(r.error().message.size(), 400u);
    }
  }
  EXPECT_GT(refused, 1000);  // the corruptions do reach the checks
  EXPECT_GT(parsed, 10);     // and harmless ones (padding, data bytes) still parse
}

// Found by fuzz_image: a PNG header claiming 4e9 x 4e9 pixels overflowed the signed product of its sides.
TEST(ImageBytes, HeaderSizesAreCheckedWithoutOverflow) {
  std::vector<std::uint8_t> png = {0x89, 'P',  'N',  'G',  '\r', '\n', 0x1a, '\n', 0,    0,
                                   0,    13,   'I',  'H',  'D',  'R',  0xee, 0x6b, 0x28, 0x00,
                                   0xee, 0x6b, 0x28, 0x00, 8,    2,    0,    0,    0};
  const auto size = peek_image_size(png);
  ASSERT_TRUE(size.has_value());
  EXPECT_EQ(size->first, 4000000000L);
  const auto r = decode_image(png, 1L << 20);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("4000000000x4000000000 pixels, more than the limit"), std::string::npos)
      << r.error().message;
}
