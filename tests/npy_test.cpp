#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>

#include "i2p/data/depth_prior.hpp"
#include "i2p/data/npy.hpp"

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
  auto a = parse_npy(npy_bytes("{'descr': '<f2', 'fortran_order': False, 'shape': (1, 4), }", h, sizeof h), "d");
  ASSERT_TRUE(a.ok()) << a.error().message;
  EXPECT_EQ(a->dtype, "<f2");
  EXPECT_EQ(a->values, (std::vector<float>{1.0f, 1.5f, -2.0f, 65504.0f}));
}

TEST(Npy, ClearErrors) {
  const double d[2] = {1, 2};
  const float f[2] = {1, 2};
  EXPECT_NE(error_of(npy_bytes("{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }", d, sizeof d)).find("dtype <f8"),
            std::string::npos);
  EXPECT_NE(error_of(npy_bytes("{'descr': '<f4', 'fortran_order': True, 'shape': (2,), }", f, sizeof f)).find("Fortran"),
            std::string::npos);
  EXPECT_NE(error_of(npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (4,), }", f, sizeof f)).find("truncated"),
            std::string::npos);
  std::vector<std::uint8_t> nope(16, 0);
  nope[0] = 'N';
  EXPECT_NE(error_of(nope).find("bad magic"), std::string::npos);
  auto ok = encode_npy({2}, {1, 2});
  ok.resize(20);
  EXPECT_NE(error_of(ok).find("truncated"), std::string::npos);
  EXPECT_NE(error_of(npy_bytes("{'descr': '>f4', 'fortran_order': False, 'shape': (2,), }", f, sizeof f)).find("dtype"),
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
