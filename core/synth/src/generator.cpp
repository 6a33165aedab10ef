// Procedural road scenes by family. Every random choice comes from one seeded stream per family, so a
// (seed, family) is a scene.
#include "i2p/synth/generator.hpp"

#include <algorithm>
#include <cmath>

#include "i2p/common/named_enum.hpp"
#include "i2p/data/random.hpp"
#include "street_families.hpp"

namespace i2p::synth {

namespace {
constexpr std::array<EnumName<SceneFamily>, 6> kSceneFamilyNames = {{{SceneFamily::kUrban, "urban"},
                                                                     {SceneFamily::kHighway, "highway"},
                                                                     {SceneFamily::kRural, "rural"},
                                                                     {SceneFamily::kSuburban, "suburban"},
                                                                     {SceneFamily::kCorridor, "corridor"},
                                                                     {SceneFamily::kMixed, "mixed"}}};
}  // namespace

Result<SceneFamily> parse_scene_family(const std::string& name) {
  return parse_enum(name, kSceneFamilyNames, "scene family");
}

std::string scene_family_name(SceneFamily family) { return enum_name(family, kSceneFamilyNames); }

std::vector<SceneFamily> all_scene_families() {
  return {SceneFamily::kUrban, SceneFamily::kHighway, SceneFamily::kRural, SceneFamily::kSuburban,
          SceneFamily::kCorridor};
}

SceneFamily resolve_scene_family(SceneFamily family, std::uint64_t seed) {
  if (family != SceneFamily::kMixed) return family;
  constexpr SceneFamily kDrawn[] = {SceneFamily::kUrban, SceneFamily::kHighway, SceneFamily::kRural,
                                    SceneFamily::kSuburban};
  data::Rng rng(data::derive_seed(seed, {0xFA5117}));
  return kDrawn[rng.index(std::size(kDrawn))];
}

Scene generate_scene(std::uint64_t seed, SceneInfo* info_out, SceneFamily family) {
  family = resolve_scene_family(family, seed);
  // Each family its own stream: the urban family keeps the generator's original one.
  const std::uint64_t salt = family == SceneFamily::kUrban ? 0x5CE7E : 0x5CE7E0 + static_cast<int>(family);
  data::Rng rng(data::derive_seed(seed, {salt}));
  Scene scene;
  SceneInfo info;
  info.family = scene_family_name(family);
  switch (family) {
    case SceneFamily::kHighway:
      detail::build_highway(scene, rng, info);
      break;
    case SceneFamily::kRural:
      detail::build_rural_road(scene, rng, info);
      break;
    case SceneFamily::kSuburban:
      detail::build_suburban_street(scene, rng, info);
      break;
    case SceneFamily::kCorridor:
      detail::build_corridor(scene, rng, info);
      break;
    default:
      detail::build_urban_street(scene, rng, info);
  }
  scene.max_height_m = 30.0f;
  scene.build();
  info.primitives = static_cast<int>(scene.primitives.size());
  if (info_out) *info_out = info;
  return scene;
}

void clear_corridor(Scene& scene, float x0, float x1, float yc, float half_width) {
  auto meets = [&](const Primitive& p) {
    float ex = p.half.x(), ey = p.half.y();
    if (p.kind == Primitive::Kind::kBox) {  // xy bounding box of the yawed rectangle
      ex = std::abs(p.cos_yaw) * p.half.x() + std::abs(p.sin_yaw) * p.half.y();
      ey = std::abs(p.sin_yaw) * p.half.x() + std::abs(p.cos_yaw) * p.half.y();
    }
    return p.center.x() + ex >= x0 && p.center.x() - ex <= x1 &&
           std::abs(p.center.y() - yc) - ey <= half_width;
  };
  scene.primitives.erase(std::remove_if(scene.primitives.begin(), scene.primitives.end(), meets),
                         scene.primitives.end());
  scene.build();
}

}  // namespace i2p::synth
