// What the service accepts from a client, in one place: the request decoding checks these before it
// allocates or decodes, error messages quote at most max_echo_chars of any client string, and
// GetServerInfo reports them (ServerInfo.limits). Sizes of whole messages are the server's
// --max-message-mb; everything else a request can ask for is bounded here.
#pragma once

#include <cstddef>
#include <string>

#include "i2p/common/result.hpp"
#include "i2p/common/text.hpp"
#include "i2p/data/npy.hpp"
#include "i2p/data/protocol.hpp"
#include "i2p/v1/registration.pb.h"

namespace i2p::api {

struct RequestLimits {
  std::size_t max_request_id_chars = 128;      // RegisterRequest.request_id
  std::size_t max_engine_name_chars = 64;      // RegisterRequest.engine
  std::size_t max_key_chars = 200;             // depth_key, PutDepthPriorRequest.key (they name files)
  std::size_t max_echo_chars = kMaxEchoChars;  // of any client string repeated in a message
  std::size_t max_npy_header_bytes = data::kMaxNpyHeaderBytes;  // a .npy map's header dict
  // Images: exactly the protocol's input size, or any size whose resize by image_scale covers the crop and
  // whose sides are at most max_image_side_factor times what that resize needs (checked on the PNG / JPEG
  // header before decoding). KITTI protocol (512x160 at 0.5): up to 4096x1280.
  int max_image_side_factor = 4;
  int min_image_width = 0, min_image_height = 0;  // px, the smallest a resize by image_scale may start from
  int max_image_width = 0, max_image_height = 0;  // px
  // Clouds: at least this many points, spread over a box at least min_cloud_extent_m on its longest side,
  // and after the protocol's voxel grid at least min_cloud_voxels occupied voxels.
  int min_cloud_points = 100;
  double min_cloud_extent_m = 1.0;
  int min_cloud_voxels = 100;
  // The optional scanner fields: |scanner_origin_cam_m| at most max_scanner_offset_m (m), and
  // |scanner_top_elevation_deg| at most max_scanner_elevation_deg (deg).
  double max_scanner_offset_m = 10.0;
  double max_scanner_elevation_deg = 60.0;
};

// The limits of a server preparing inputs with `protocol` (the image sides follow from it).
RequestLimits request_limits(const data::ProtocolSettings& protocol);

// The limits as GetServerInfo reports them.
void to_proto(const RequestLimits& limits, v1::RequestLimits* out);

// An image of width x height is acceptable for `protocol` (field names it in the error).
Status check_image_size(long width, long height, const data::ProtocolSettings& protocol,
                        const RequestLimits& limits, const std::string& field);

// A client string bounded to `max_chars` (else INVALID_ARGUMENT naming the field, its length and an excerpt).
Status check_length(const std::string& value, std::size_t max_chars, const std::string& field);

}  // namespace i2p::api
