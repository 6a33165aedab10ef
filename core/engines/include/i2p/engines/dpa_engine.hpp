// Engine `dpa`: the DPA-I2P network (core/model) loaded from an i2p-train checkpoint, one forward pass per
// batch (for an external-coarse checkpoint, after the `geometric` engine has given the start poses). Inputs
// must already be at the checkpoint's image size (the protocol's 160x512 crop, as the service and the
// evaluation harness prepare them). No LibTorch in this header.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "i2p/engines/engine.hpp"
#include "i2p/engines/verification.hpp"
#include "i2p/model/sample.hpp"

namespace i2p::engines {

// A view of the input's arrays (valid while the input lives); no prior -> depth_m = nullptr.
model::SampleView sample_view(const data::RegistrationInput& input);

struct DpaEngineOptions {
  std::string checkpoint;  // required
  bool ransac_pnp =
      false;  // re-solve the final correspondences with OpenCV's solvePnPRansac (EPnP), as ICL evaluates
  int threads = 0;             // LibTorch intra-op threads; 0 = leave LibTorch's setting
  std::uint64_t seed = 0;      // point sampling inside the network's input preparation
  double inlier_px = 8.0;      // RANSAC inlier threshold on the network's correspondences, pixels
  double min_agreement = 0.5;  // confident when the prior agreement (verification.hpp) reaches this
  int min_points = 100;        // ... with at least this many cloud points seen in the image
  // Checkpoints trained with external_coarse (i2p-train --external-coarse) start from the `geometric`
  // engine's pose (default settings) and refine it. accept_always = false: the refined pose replaces the
  // start only when the prior agreement prefers it, and `confident` is the geometric engine's flag; true: the
  // network's pose is returned as it is (to measure the network alone).
  bool accept_always = false;
};

Result<std::unique_ptr<Engine>> make_dpa_engine(const DpaEngineOptions& options);

}  // namespace i2p::engines
