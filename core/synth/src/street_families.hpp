// The builders of the scene families (generator.hpp, SceneFamily). Each appends materials and primitives to
// an empty Scene and sets its ground layout from one seeded stream; generate_scene() builds the grid.
// Frame: x along the road, y left, z up; the ego LiDAR stands at (0, 0) in a right-hand lane, so nothing
// but other vehicles is placed on the road and nothing within a few metres of the ego vehicle.
#pragma once

#include "i2p/data/random.hpp"
#include "i2p/synth/generator.hpp"

namespace i2p::synth::detail {

void build_urban_street(Scene& scene, data::Rng& rng, SceneInfo& info);
void build_highway(Scene& scene, data::Rng& rng, SceneInfo& info);
void build_rural_road(Scene& scene, data::Rng& rng, SceneInfo& info);
void build_suburban_street(Scene& scene, data::Rng& rng, SceneInfo& info);
void build_corridor(Scene& scene, data::Rng& rng, SceneInfo& info);

}  // namespace i2p::synth::detail
