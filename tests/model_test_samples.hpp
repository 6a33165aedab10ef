// Shared by the model's test files: protocol samples of synthetic scenes and the network's inputs and
// ground truth for them.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <vector>

#include "i2p/data/protocol.hpp"
#include "i2p/engines/dpa_engine.hpp"
#include "i2p/eval/harness.hpp"
#include "i2p/model/network.hpp"

namespace i2p::model::test {

// Protocol samples of synthetic scenes (the default simulated prior).
inline std::vector<data::Sample> synthetic_samples(int count, std::uint64_t seed,
                                                   data::CropMode crop = data::CropMode::kCentre) {
  eval::SyntheticSourceOptions o;
  o.count = count;
  o.seed = seed;
  o.crop = crop;
  auto src = eval::make_synthetic_source(o);
  std::vector<data::Sample> out;
  for (int i = 0; i < count; ++i) out.push_back((*src)->sample(static_cast<size_t>(i)).value());
  return out;
}

inline NetworkInputs inputs_of(const std::vector<data::Sample>& samples, const ModelConfig& c,
                               std::uint64_t seed = 0) {
  std::vector<SampleView> views;
  for (const auto& s : samples) views.push_back(engines::sample_view(s.input));
  return make_inputs(views, c, seed).value();
}

inline torch::Tensor ground_truth(const std::vector<data::Sample>& samples) {
  std::vector<geometry::Pose> p;
  for (const auto& s : samples) p.push_back(s.T_cam_cloud_gt);
  return poses_to_tensor(p);
}

}  // namespace i2p::model::test
