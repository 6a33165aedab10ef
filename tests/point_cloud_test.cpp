#include "i2p/data/point_cloud.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <set>
#include <vector>

using namespace i2p::data;

TEST(PackedPoints, ParsesAndRejects) {
  const float xyzi[8] = {1, 2, 3, 0.5f, 4, 5, 6, 0.25f};
  auto c = parse_packed_float32(xyzi, sizeof xyzi, 4);
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->size(), 2);
  EXPECT_FLOAT_EQ(c->xyz_m(2, 1), 6.0f);
  EXPECT_FLOAT_EQ(c->intensity[1], 0.25f);
  auto xyz = parse_packed_float32(xyzi, sizeof(float) * 6, 3);
  ASSERT_TRUE(xyz.ok());
  EXPECT_FALSE(xyz->has_intensity());

  auto bad_count = parse_packed_float32(xyzi, 20, 4);
  ASSERT_FALSE(bad_count.ok());
  EXPECT_NE(bad_count.error().message.find("20 bytes is not a multiple of 16"), std::string::npos);
  EXPECT_FALSE(parse_packed_float32(xyzi, 0, 3).ok());
  float nan[3] = {1, NAN, 2};
  auto n = parse_packed_float32(nan, sizeof nan, 3);
  ASSERT_FALSE(n.ok());
  EXPECT_NE(n.error().message.find("point 0 has a non-finite value"), std::string::npos);
}

TEST(VoxelGrid, ReplacesEachCellByItsCentroid) {
  PointCloud c;
  c.xyz_m.resize(3, 5);
  c.xyz_m << 0.01f, 0.03f, 0.25f, -0.01f, 0.05f,  //
      0.01f, 0.01f, 0.01f, 0.01f, 0.09f,          //
      0.01f, 0.05f, 0.01f, 0.01f, 0.01f;
  c.intensity.resize(5);
  c.intensity << 1, 0, 1, 1, 0.5f;
  const PointCloud v = voxel_downsample(c, 0.1);
  // Cells: {0, 1, 4} -> [0, 0.1)^3, {2} -> x in [0.2, 0.3), {3} -> x in [-0.1, 0).
  ASSERT_EQ(v.size(), 3);
  EXPECT_NEAR(v.xyz_m(0, 0), (0.01f + 0.03f + 0.05f) / 3, 1e-6);
  EXPECT_NEAR(v.xyz_m(1, 0), (0.01f + 0.01f + 0.09f) / 3, 1e-6);
  EXPECT_NEAR(v.intensity[0], 0.5f, 1e-6);
  EXPECT_NEAR(v.xyz_m(0, 1), 0.25f, 1e-6);
  EXPECT_NEAR(v.xyz_m(0, 2), -0.01f, 1e-6);
}

// Found by fuzz_velodyne: coordinates far beyond the grid (a file's float32 can hold 4e38) made the cell
// index conversion undefined (3e38 m / 0.1 m is beyond int64). They are clamped onto the grid's edge; points
// on the grid are unaffected.
TEST(VoxelGrid, CoordinatesBeyondTheGridAreClampedNotUndefined) {
  PointCloud c;
  c.xyz_m.resize(3, 4);
  c.xyz_m << 3e38f, -3e38f, 1.0f, 1.02f,  //
      0.f, 0.f, 2.0f, 2.01f,              //
      1e30f, -1e30f, 3.0f, 3.03f;
  const PointCloud v = voxel_downsample(c, 0.1);
  ASSERT_EQ(v.size(), 3);  // the two far points on opposite edges, the two near ones in one cell
  EXPECT_NEAR(v.xyz_m(0, 2), 1.01f, 1e-5);
  EXPECT_NEAR(v.xyz_m(2, 2), 3.015f, 1e-5);
}

TEST(Sampling, ExactCountWithoutRepetitionWhenEnough) {
  PointCloud c;
  c.xyz_m.resize(3, 1000);
  for (int i = 0; i < 1000; ++i) c.xyz_m.col(i) << static_cast<float>(i), 0, 0;
  Rng rng(5);
  const PointCloud s = sample_points(c, 400, rng);
  ASSERT_EQ(s.size(), 400);
  std::set<float> seen;
  for (int i = 0; i < 400; ++i) seen.insert(s.xyz_m(0, i));
  EXPECT_EQ(seen.size(), 400u);
  Rng again(5);
  EXPECT_TRUE(sample_points(c, 400, again).xyz_m.isApprox(s.xyz_m));  // same seed, same sample
}

TEST(Sampling, RepeatsWhenFewerAndKeepsEveryPoint) {
  PointCloud c;
  c.xyz_m.resize(3, 10);
  for (int i = 0; i < 10; ++i) c.xyz_m.col(i) << static_cast<float>(i), 1, 2;
  Rng rng(9);
  const PointCloud s = sample_points(c, 25, rng);
  ASSERT_EQ(s.size(), 25);
  std::set<float> seen;
  for (int i = 0; i < 25; ++i) seen.insert(s.xyz_m(0, i));
  EXPECT_EQ(seen.size(), 10u);
}

TEST(Rng, DeterministicUniformAndNormal) {
  Rng a(42), b(42), c(43);
  EXPECT_EQ(a.next(), b.next());
  EXPECT_NE(Rng(42).next(), c.next());
  double sum = 0, sq = 0;
  Rng r(7);
  for (int i = 0; i < 20000; ++i) {
    const double x = r.normal();
    sum += x;
    sq += x * x;
  }
  EXPECT_NEAR(sum / 20000, 0, 0.03);
  EXPECT_NEAR(sq / 20000, 1, 0.05);
  for (int i = 0; i < 1000; ++i) EXPECT_LT(r.index(7), 7u);
  EXPECT_NE(derive_seed(1, {2, 3}), derive_seed(1, {3, 2}));
}

// The lane-wise pass against Eigen's own reductions, for every remainder of the four-point lanes.
TEST(PackedPoints, BoundingBoxMatchesTheReductionForAnySize) {
  Rng rng(11);
  for (Eigen::Index n = 1; n <= 23; ++n) {
    PointCloud c;
    c.xyz_m = Eigen::Matrix3Xf::Random(3, n) * 50.0f;
    c.xyz_m(static_cast<Eigen::Index>(rng.index(3)), n - 1) = -1e4f;  // an extreme in the tail
    const Eigen::AlignedBox3f box = bounding_box(c);
    EXPECT_EQ(box.min(), c.xyz_m.rowwise().minCoeff()) << n << " points";
    EXPECT_EQ(box.max(), c.xyz_m.rowwise().maxCoeff()) << n << " points";
  }
  EXPECT_TRUE(bounding_box(PointCloud{}).isEmpty());
}

TEST(PackedPoints, NamesTheFirstNonFiniteValueOfAnyLayout) {
  std::vector<float> v(4 * 9, 1.0f);
  v[4 * 6 + 3] = INFINITY;  // the intensity of point 6
  auto c = parse_packed_float32(v.data(), v.size() * sizeof(float), 4);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.error().message.find("point 6 has a non-finite value"), std::string::npos);
  v[4 * 6 + 3] = 1.0f;
  auto ok = parse_packed_float32(v.data(), v.size() * sizeof(float), 4);
  ASSERT_TRUE(ok.ok());
  EXPECT_FLOAT_EQ(ok->intensity[8], 1.0f);
  v[7] = -NAN;  // xyz layout: value 7 is point 2's y
  auto x = parse_packed_float32(v.data(), 3 * 5 * sizeof(float), 3);
  ASSERT_FALSE(x.ok());
  EXPECT_NE(x.error().message.find("point 2 has a non-finite value"), std::string::npos);
  v[7] = 1.0f;
  v[3 * 4 + 1] = INFINITY;  // past the last whole group of four points
  auto tail = parse_packed_float32(v.data(), 3 * 5 * sizeof(float), 3);
  ASSERT_FALSE(tail.ok());
  EXPECT_NE(tail.error().message.find("point 4 has a non-finite value"), std::string::npos);
}

TEST(PackedPoints, TheParsedBoxIsTheCloudsBoundingBoxInBothLayouts) {
  Rng rng(5);
  for (const int floats : {3, 4})
    for (const size_t n : {1, 2, 7, 40}) {
      std::vector<float> v(n * static_cast<size_t>(floats));
      for (auto& x : v) x = static_cast<float>(rng.uniform(-80, 80));
      Eigen::AlignedBox3f box;
      auto c = parse_packed_float32(v.data(), v.size() * sizeof(float), floats, &box);
      ASSERT_TRUE(c.ok());
      const Eigen::AlignedBox3f expected = bounding_box(*c);
      EXPECT_EQ(box.min(), expected.min()) << floats << " floats, " << n << " points";
      EXPECT_EQ(box.max(), expected.max()) << floats << " floats, " << n << " points";
    }
}

// The xyz layout is copied in the pass that checks it: every value arrives, for every remainder of the
// four-point lanes and from a source at any byte alignment.
TEST(PackedPoints, XyzValuesArriveUnchangedFromAnyAlignment) {
  Rng rng(9);
  for (Eigen::Index n = 1; n <= 23; ++n)
    for (size_t offset = 0; offset < 4; ++offset) {
      std::vector<float> v(static_cast<size_t>(3 * n));
      for (auto& x : v) x = static_cast<float>(rng.uniform(-80, 80));
      std::vector<unsigned char> bytes(offset + v.size() * sizeof(float));
      std::memcpy(bytes.data() + offset, v.data(), v.size() * sizeof(float));
      auto c = parse_packed_float32(bytes.data() + offset, v.size() * sizeof(float), 3);
      ASSERT_TRUE(c.ok());
      ASSERT_EQ(c->size(), n);
      EXPECT_EQ(c->xyz_m, Eigen::Map<const Eigen::Matrix3Xf>(v.data(), 3, n))
          << n << " points, offset " << offset;
    }
}

// A non-finite coordinate anywhere (inside the eight-point blocks of the check or in their remainder) is
// found and named by its point.
TEST(PackedPoints, EveryNonFiniteCoordinateIsFoundWherever) {
  for (Eigen::Index n = 1; n <= 19; ++n)
    for (Eigen::Index k = 0; k < 3 * n; ++k)
      for (const float bad : {NAN, INFINITY, -INFINITY}) {
        std::vector<float> v(static_cast<size_t>(3 * n), 2.5f);
        v[static_cast<size_t>(k)] = bad;
        auto c = parse_packed_float32(v.data(), v.size() * sizeof(float), 3);
        ASSERT_FALSE(c.ok()) << n << " points, value " << k;
        EXPECT_NE(c.error().message.find("point " + std::to_string(k / 3) + " has"), std::string::npos)
            << c.error().message;
      }
}
