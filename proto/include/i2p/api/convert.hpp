// Conversions between the i2p.v1 messages and the core types. Decoding checks everything a client can get
// wrong and names the field in the error (INVALID_ARGUMENT); encoding is what the client tool and the tests
// send.
#pragma once

#include <cstdint>
#include <string>

#include "i2p/api/limits.hpp"
#include "i2p/common/result.hpp"
#include "i2p/data/depth_prior.hpp"
#include "i2p/data/image.hpp"
#include "i2p/data/point_cloud.hpp"
#include "i2p/data/protocol.hpp"
#include "i2p/geometry/camera.hpp"
#include "i2p/geometry/pose.hpp"
#include "i2p/v1/registration.pb.h"

namespace i2p::api {

namespace v1 = ::i2p::v1;

// "INVALID_ARGUMENT" etc. for a grpc::StatusCode value.
std::string status_code_name(int code);
// The grpc::StatusCode value an error code is answered with (kIoError is INTERNAL: the server's own files).
int grpc_code(ErrorCode code);

// ------------------------------------------------------------------------------------------- decoding

// Fills quaternion (w, x, y, z), translation in metres and the row-major 4x4 matrix.
void to_proto(const geometry::Pose& T, v1::Pose* out);
// Reads quaternion + translation (the matrix is ignored); `field` names the message in errors.
Result<geometry::Pose> from_proto(const v1::Pose& pose, const std::string& field);
// A finite point within max_norm_m of the origin; `field` names the message in errors.
Result<Eigen::Vector3d> from_proto(const v1::Vector3& v, const std::string& field, double max_norm_m);

// PNG/JPEG bytes or raw RGB8 with its size; the size (from the file's header, before decoding) must be one
// `limits` accept for `protocol` (check_image_size).
Result<data::ImageRgb8> decode_image(const v1::Image& image, const data::ProtocolSettings& protocol,
                                     const RequestLimits& limits);
// Positive finite focal lengths and a principal point inside the width x height image.
Result<geometry::PinholeCamera> decode_intrinsics(const v1::Intrinsics& k, int width, int height);
// Packed float32 points, every value finite and within 100 km, at least limits.min_cloud_points of them
// spanning at least limits.min_cloud_extent_m.
Result<data::PointCloud> decode_cloud(const v1::PointCloud& cloud, const RequestLimits& limits);
// A raw float32 or .npy map; `field` (e.g. "depth_prior.depth_m") names it in errors.
Result<data::GridF> decode_map(const v1::FloatMap& map, const std::string& field);
// Depth + confidence of the stated kind, checked (sizes agree, finite, ranges) and normalised to C-bar.
Result<data::DepthPrior> decode_depth_prior(const v1::DepthPrior& prior, const std::string& field);

// A 128-bit content hash (XXH3) of an inline depth prior (maps and kind), stable across processes and
// machines: the cache key of an inline prior ("h:" + 32 hex digits). Client-chosen keys may not start with
// "h:".
std::string content_key(const v1::DepthPrior& prior);

// ------------------------------------------------------------------------------------------- encoding

enum class ImageEncoding { kRaw, kPng };

// The image (raw RGB8 or PNG), intrinsics, the cloud as packed float32 (xyz, or xyzi when `with_intensity`
// and the cloud has intensities; no engine uses them yet) and, when `with_prior` and the input has one, its
// prior inline as raw float32 with a normalised confidence.
v1::RegisterRequest make_request(const data::RegistrationInput& input, ImageEncoding encoding,
                                 bool with_prior, bool with_intensity = false);
void encode_depth_prior(const data::DepthPrior& prior, v1::DepthPrior* out);

}  // namespace i2p::api
