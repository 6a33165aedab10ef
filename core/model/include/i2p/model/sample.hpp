// One sample as the DPA-I2P network sees it: plain pointers, no LibTorch, so engines can fill it cheaply.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>

#include "i2p/geometry/camera.hpp"

namespace i2p::model {

// One sample as the network sees it, already at the protocol's sizes (config.image_width x image_height).
struct SampleView {
  const std::uint8_t* rgb = nullptr;  // height x width x 3, row-major
  const float* depth_m = nullptr;     // height x width metric z-depth (0 = none); nullptr = no prior at all
  const float* confidence = nullptr;  // height x width C-bar in [0, 1]; required when depth_m is given
  geometry::PinholeCamera camera;     // intrinsics of this image
  const float* xyz = nullptr;         // cloud in its own frame, metres
  size_t num_points = 0;
  int point_stride = 3;  // floats between consecutive points (3 for xyz, 4 for xyzi)
  // When set, the cloud's point sampling is seeded from it and make_inputs' seed alone, so a sample's inputs
  // do not depend on its place in the batch (a served request must not depend on its batch neighbours);
  // unset, from the seed and the place (training's batches).
  std::optional<std::uint64_t> sampling_key;
};

}  // namespace i2p::model
