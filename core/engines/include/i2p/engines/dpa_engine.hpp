// Engine `dpa`: the DPA-I2P network (core/model) loaded from an i2p-train checkpoint, one forward pass per
// batch. Inputs must already be at the checkpoint's image size (the protocol's 160x512 crop, as the service
// and the evaluation harness prepare them). No LibTorch in this header.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "i2p/engines/engine.hpp"
#include "i2p/model/sample.hpp"

namespace i2p::engines {

// A view of the input's arrays (valid while the input lives); no prior -> depth_m = nullptr.
model::SampleView sample_view(const data::RegistrationInput& input);

struct DpaEngineOptions {
  std::string checkpoint;   // required
  bool ransac_pnp = false;  // re-solve the final correspondences with OpenCV's solvePnPRansac (EPnP), as ICL evaluates
  int threads = 0;          // LibTorch intra-op threads; 0 = leave LibTorch's setting
  std::uint64_t seed = 0;   // point sampling inside the network's input preparation
  double inlier_px = 8.0;   // RANSAC inlier threshold on the network's correspondences, pixels
  double min_fitness = 0.5; // confident when the prior agreement (below) reaches this
  int min_points = 100;     // ... with at least this many cloud points seen in the image
};

// An independent check of a pose that the network's own correspondences cannot give (a PnP fits its own
// keypoints whatever the pose): cloud points projected under T_cam_cloud into the image, and the share of
// them, where the prior has depth, whose camera depth agrees with the prior's within max(0.5 m, 10 %). Ground
// points (within 0.3 m of the cloud's ground height; the frame is gravity-aligned, y down) are left out: the
// ground agrees under any yaw and ground-plane shift.
// Occluded points count against it, so a correct pose scores about 0.6-0.9 on the protocol's data and a wrong
// one near 0. At most max_points points are tested (every k-th).
struct PriorAgreement {
  double share = 0;  // in [0, 1]
  int tested = 0;    // points in the image with prior depth
};
PriorAgreement prior_agreement(const data::RegistrationInput& input, const geometry::Pose& T_cam_cloud, int max_points = 4000);

Result<std::unique_ptr<Engine>> make_dpa_engine(const DpaEngineOptions& options);

}  // namespace i2p::engines
