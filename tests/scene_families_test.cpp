// The scene families of i2p-synth (generator.hpp, SceneFamily): names, determinism, a free ego vehicle, the
// mixed draw, what makes each family what it is, and the corridor's ambiguity along its axis.
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "i2p/data/random.hpp"
#include "i2p/synth/generator.hpp"

using namespace i2p;

namespace {

// Rays from random points above the road in random directions, and the same rays moved by dx along the
// road: the share whose first hits differ (distance or material), among rays that hit within |x| < 100 m.
double share_changed_by_shift(const synth::Scene& scene, std::uint64_t seed) {
  data::Rng rng(seed);
  int compared = 0, changed = 0;
  for (int k = 0; k < 400; ++k) {
    const float w = scene.ground.road_half_width_m, yc = scene.ground.road_centre_y_m;
    synth::Ray a{{static_cast<float>(rng.uniform(-20, 20)), yc + static_cast<float>(rng.uniform(-w, w) * 0.8),
                  static_cast<float>(rng.uniform(0.5, 2.5))},
                 {static_cast<float>(rng.normal()), static_cast<float>(rng.normal()),
                  static_cast<float>(rng.normal() * 0.3)}};
    synth::Ray b = a;
    b.origin.x() += static_cast<float>(rng.uniform(-30, 30));
    synth::Hit ha, hb;
    const bool hit_a = scene.intersect(a, 200, ha), hit_b = scene.intersect(b, 200, hb);
    if ((hit_a && std::abs(ha.point.x()) > 100) || (hit_b && std::abs(hb.point.x()) > 100)) continue;
    if (!hit_a && !hit_b) continue;
    ++compared;
    if (hit_a != hit_b || std::abs(ha.t - hb.t) > 1e-3f * std::max(1.0f, ha.t) || ha.material != hb.material)
      ++changed;
  }
  return compared ? static_cast<double>(changed) / compared : 0.0;
}

}  // namespace

TEST(SceneFamilies, NamesRoundTripAndAnUnknownNameIsRefused) {
  for (auto f : synth::all_scene_families()) {
    auto parsed = synth::parse_scene_family(synth::scene_family_name(f));
    ASSERT_TRUE(parsed.ok()) << synth::scene_family_name(f);
    EXPECT_EQ(*parsed, f);
  }
  EXPECT_EQ(*synth::parse_scene_family("mixed"), synth::SceneFamily::kMixed);
  auto bad = synth::parse_scene_family("motorway");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("motorway"), std::string::npos);
  EXPECT_NE(bad.error().message.find("highway"), std::string::npos);  // lists what is known
}

TEST(SceneFamilies, EachIsDeterministicKeepsTheEgoFreeAndScansLikeKitti) {
  for (auto family : synth::all_scene_families())
    for (std::uint64_t seed = 0; seed < 6; ++seed) {
      const std::string name = synth::scene_family_name(family) + " seed " + std::to_string(seed);
      synth::SceneInfo info, again;
      const auto scene = synth::generate_scene(seed, &info, family);
      const auto scene2 = synth::generate_scene(seed, &again, family);
      EXPECT_EQ(info.family, synth::scene_family_name(family)) << name;
      ASSERT_EQ(scene.primitives.size(), scene2.primitives.size()) << name;
      for (size_t i = 0; i < scene.primitives.size(); ++i)
        ASSERT_EQ(scene.primitives[i].center, scene2.primitives[i].center) << name;
      // The ego vehicle (about 4.5 x 1.8 x 2.5 m around the LiDAR) stands on an empty road: rays down from
      // 2.5 m over its footprint meet the ground first (crowns and lamp arms may overhang it).
      for (float x = -3.0f; x <= 3.0f; x += 0.25f)
        for (float y = -1.2f; y <= 1.2f; y += 0.2f) {
          synth::Hit hit;
          ASSERT_TRUE(scene.intersect({{x, y, 2.5f}, {0, 0, -1}}, 10, hit));
          EXPECT_NEAR(hit.t, 2.5f, 1e-3f) << name << " at (" << x << ", " << y << ")";
        }
      EXPECT_LT(std::abs(scene.ground.road_centre_y_m), scene.ground.road_half_width_m) << name;
      // A KITTI-like scan: most beams return (the families differ in what, not in whether).
      const auto cloud = synth::simulate_scan(scene, synth::LidarSettings{}, seed);
      EXPECT_GT(cloud.size(), 90000u) << name;
    }
}

TEST(SceneFamilies, MixedDrawsTheFourEverydayFamiliesAndNeverTheCorridor) {
  std::set<synth::SceneFamily> drawn;
  for (std::uint64_t seed = 0; seed < 60; ++seed) {
    const auto f = synth::resolve_scene_family(synth::SceneFamily::kMixed, seed);
    drawn.insert(f);
    synth::SceneInfo mixed, direct;
    const auto a = synth::generate_scene(seed, &mixed, synth::SceneFamily::kMixed);
    const auto b = synth::generate_scene(seed, &direct, f);
    EXPECT_EQ(mixed.family, direct.family);
    EXPECT_EQ(a.primitives.size(), b.primitives.size());
  }
  EXPECT_EQ(drawn, (std::set<synth::SceneFamily>{synth::SceneFamily::kUrban, synth::SceneFamily::kHighway,
                                                 synth::SceneFamily::kRural, synth::SceneFamily::kSuburban}));
  for (auto f : synth::all_scene_families()) EXPECT_EQ(synth::resolve_scene_family(f, 7), f);
}

TEST(SceneFamilies, EachFamilyHasItsCrossSection) {
  for (std::uint64_t seed = 0; seed < 20; ++seed) {
    const auto highway = synth::generate_scene(seed, nullptr, synth::SceneFamily::kHighway);
    EXPECT_GE(highway.ground.road_half_width_m, 1.0f + 2 * 3.5f + 2.0f);
    int dashed = 0;
    for (const auto& line : highway.ground.lines) dashed += line.dash_period_m > 0;
    EXPECT_GE(dashed, 2) << "highway seed " << seed << ": lane lines between lanes";
    const auto rural = synth::generate_scene(seed, nullptr, synth::SceneFamily::kRural);
    EXPECT_LE(rural.ground.road_half_width_m, 3.5f);
    const auto corridor = synth::generate_scene(seed, nullptr, synth::SceneFamily::kCorridor);
    for (const auto& line : corridor.ground.lines) EXPECT_EQ(line.dash_period_m, 0.0f) << "solid lines only";
  }
}

// The corridor is built to be ambiguous: moved along its axis, every ray meets the same surface at the same
// distance. The other families are not (posts, trees, dashes, vehicles), so the property tells them apart.
TEST(SceneFamilies, TheCorridorLooksTheSameWhenMovedAlongItsAxis) {
  for (std::uint64_t seed = 0; seed < 8; ++seed) {
    const auto corridor = synth::generate_scene(seed, nullptr, synth::SceneFamily::kCorridor);
    EXPECT_EQ(share_changed_by_shift(corridor, seed), 0.0) << "corridor seed " << seed;
    for (auto f : {synth::SceneFamily::kHighway, synth::SceneFamily::kRural, synth::SceneFamily::kSuburban,
                   synth::SceneFamily::kUrban}) {
      const auto scene = synth::generate_scene(seed, nullptr, f);
      EXPECT_GT(share_changed_by_shift(scene, seed), 0.02) << synth::scene_family_name(f) << " seed " << seed;
    }
  }
}

// LidarSettings::foliage_depth_m: a scanner's returns from foliage lie behind the crown's surface by the
// asked mean depth (capped), every other return on its surface; at 0 foliage returns lie on the surface too.
// Each return's ray is cast again from the scanner: a ray that grazes a crown's rim may meet another surface
// than the scan's own did, so the bounds hold for nearly all returns, not every one.
TEST(SceneFamilies, FoliageIsPorousToTheScannerWhenAskedAndOnlyThen) {
  const double cap = synth::LidarSettings::kFoliageDepthCap;
  for (double depth_m : {0.0, 0.5}) {
    SCOPED_TRACE("foliage_depth_m " + std::to_string(depth_m));
    double foliage_sum = 0, other_sum = 0;
    int foliage = 0, foliage_within = 0, other = 0;
    for (std::uint64_t seed = 0; seed < 3; ++seed) {
      const auto scene = synth::generate_scene(seed, nullptr, synth::SceneFamily::kRural);
      synth::LidarSettings lidar;
      lidar.foliage_depth_m = depth_m;
      const auto cloud = synth::simulate_scan(scene, lidar, seed);
      const Eigen::Vector3f origin(0, 0, static_cast<float>(lidar.mount_height_m));
      for (Eigen::Index i = 0; i < cloud.xyz_m.cols(); i += 3) {
        const Eigen::Vector3f p = cloud.xyz_m.col(i);
        synth::Hit hit;
        if (!scene.intersect({origin, p.normalized()}, 200, hit)) continue;
        const double behind_m = p.norm() - hit.t;  // how far the return lies behind the surface
        const bool near = behind_m > -0.1 && behind_m < cap * depth_m + 0.1;
        if (scene.material(hit.material).pattern == synth::Pattern::kFoliage) {
          ++foliage;
          if (!near) continue;
          foliage_sum += behind_m;
          ++foliage_within;
        } else if (std::abs(behind_m) < 0.1) {
          other_sum += behind_m;
          ++other;
        }
      }
    }
    ASSERT_GT(foliage, 1000);
    EXPECT_GT(foliage_within, 0.97 * foliage);
    EXPECT_NEAR(other_sum / other, 0.0, 0.01);
    // The capped exponential's mean: depth (1 - e^-cap).
    EXPECT_NEAR(foliage_sum / foliage_within, depth_m * (1 - std::exp(-cap)), 0.03);
  }
}
