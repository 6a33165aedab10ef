// A request's way from proto message to engine input, without gRPC, the cache or the batcher: every field
// decoded and checked against the limits (api/limits.hpp) before work, then the protocol's preparation
// (resize + centre crop with K following, points voxelised and sampled). The server resolves the depth prior
// in between (inline, cache, shared tier, folder); the fuzz targets run the same functions on raw bytes.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "i2p/api/limits.hpp"
#include "i2p/common/result.hpp"
#include "i2p/data/protocol.hpp"
#include "i2p/service/depth_cache.hpp"
#include "i2p/v1/registration.pb.h"

namespace i2p::service {

namespace v1 = ::i2p::v1;

// The request's own fields, decoded and checked; the depth prior is not among them.
struct DecodedRequest {
  data::ImageRgb8 image;           // at the size the client sent
  geometry::PinholeCamera camera;  // at that size
  data::PointCloud cloud;          // as sent
  std::optional<geometry::Pose> T_cam_cloud_init;
  std::optional<Eigen::Vector3d> scanner_origin_cam_m;
  std::optional<double> scanner_top_elevation_deg;
};
Result<DecodedRequest> decode_request(const v1::RegisterRequest& request,
                                      const data::ProtocolSettings& protocol,
                                      const api::RequestLimits& limits);

// Keys name files in --depth-dir: letters, digits and . _ - : only, not starting with '.', bounded in length.
Status check_key(const std::string& key, const std::string& field, const api::RequestLimits& limits);

// A decoded prior as the cache keeps it: its uploaded size, prepared for the engine's input. `field` prefixes
// errors (e.g. "depth_prior", "depth_key 'k'").
Result<CachedPriorPtr> cached_prior(data::DepthPrior prior, const data::ProtocolSettings& protocol,
                                    const std::string& field);

// The engine's input: the image prepared like the protocol (taken as is at the input size), `prior` (may be
// null) already prepared, the cloud taken as is at exactly num_points or voxelised and sampled (seeded by the
// request id, so a request always gets the same sample). INVALID_ARGUMENT when the voxels are too few.
Result<data::RegistrationInput> prepare_input(DecodedRequest decoded, const CachedPriorPtr& prior,
                                              const data::ProtocolSettings& protocol,
                                              const api::RequestLimits& limits, const std::string& id);

// The protocol's input size: an image (and prior) of this size is taken as is.
inline bool at_input_size(int width, int height, const data::ProtocolSettings& s) {
  return width == s.crop_width && height == s.crop_height;
}

}  // namespace i2p::service
