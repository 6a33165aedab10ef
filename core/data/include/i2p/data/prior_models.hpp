// Error models of a monocular metric depth network, designed independently of one another, so that an engine
// can be tried on priors its settings were not chosen on. Each maps a true depth (0 = no surface, e.g. sky)
// to a prior (depth > 0 everywhere, normalised confidence, simulated = true) and a UniDepthV2-style
// uncertainty (larger = worse, in [3.4e-4, 2981]). Default level: AbsRel 0.05-0.08 against the true depth on
// street scenes; poor: about twice the error.
//   layered    simulated_prior.hpp: a global scale, smooth cosine fields, depth-growing correlated noise,
//   biased
//              blobs, edges blurred in depth; its uncertainty knows the local terms.
//   tilt-haze  geometry errors of a network that misjudges the camera: a global scale, a tilt of the ground
//              (a ramp in log depth down the image), far range compressed, depth edges haloed in inverse
//              depth, thin near structures lost to the background (a grey opening), sky at one far depth,
//              white noise; its uncertainty knows the halo, the lost structures and the noise but neither
//              scale nor tilt.
//   lowres     a coarse network upsampled: log depth averaged over 8 px cells (16 at poor) and bilinearly
//              resampled (edges bleed over a cell, thin structures vanish), a global scale, a smooth field
//              from a coarse grid, blocky noise; its uncertainty sees only its own output (its edges and far
//              range).
//   dilated    a network sure of the road and wrong about what stands on it: near objects fattened, edge
//              pixels mixed in depth, a depth-dependent scale, a global scale, a roll and a bent ground,
//              standing structure offset from the ground, noise growing with depth; an overconfident
//              uncertainty that grows with depth only. Held out from every fit (README, "Not there yet").
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "i2p/common/result.hpp"
#include "i2p/data/simulated_prior.hpp"

namespace i2p::data {

enum class PriorModel { kLayered, kTiltHaze, kLowRes, kDilated };
// "layered" | "tilt-haze" | "lowres" | "dilated"
Result<PriorModel> parse_prior_model(const std::string& name);
std::string prior_model_name(PriorModel model);
std::vector<PriorModel> all_prior_models();

// Deterministic in (model, true depth, level, seed). kLayered is simulate_prior(true_depth, for_level(level),
// seed).
SimulatedPrior simulate_prior_model(PriorModel model, const GridF& true_depth_m, PriorLevel level,
                                    std::uint64_t seed);

}  // namespace i2p::data
