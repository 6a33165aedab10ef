// `i2p-client register --image/--cloud`: a RegisterRequest built from files on disk (an image, a KITTI .bin
// or PCD cloud, intrinsics from a KITTI calibration file or fx,fy,cx,cy, optionally a .npy prior and the
// scanner's rig values). Every malformed argument is an error naming the flag.
#pragma once

#include <optional>
#include <string>

#include "i2p/api/convert.hpp"
#include "i2p/common/result.hpp"
#include "i2p/data/image.hpp"
#include "i2p/data/point_cloud.hpp"
#include "i2p/geometry/camera.hpp"
#include "i2p/geometry/pose.hpp"
#include "i2p/v1/registration.pb.h"

namespace i2p::client {

struct FileRequestArgs {
  std::string image, cloud;  // paths: PNG/JPEG; KITTI .bin (x y z intensity float32) or .pcd
  std::string calib;         // KITTI object or odometry calibration file (its P2 gives the intrinsics)
  std::string intrinsics;    // "fx,fy,cx,cy" (px) when there is no calib
  std::string depth, confidence, confidence_kind = "uncertainty";  // .npy prior (sent as it is)
  std::string cloud_axes = "camera";      // "camera" or "lidar" (x forward, y left, z up)
  std::string scanner_origin;             // "x,y,z" (m, camera frame) or "calib"; empty: not sent
  std::optional<double> scanner_top_deg;  // the scanner's highest beam (deg); not sent when absent
  api::ImageEncoding encoding = api::ImageEncoding::kRaw;
};

struct FileRequest {
  v1::RegisterRequest request;  // request_id "cli"
  data::ImageRgb8 image;        // as read
  geometry::PinholeCamera camera;
  data::PointCloud cloud;  // in the file's frame
  // The pose the client composes onto the server's T_cam_cloud so that it refers to the file's frame
  // (identity unless cloud_axes is "lidar": then geometry::R_camaxes_lidar, no translation).
  geometry::Pose T_sent_file;
};

Result<FileRequest> request_from_files(const FileRequestArgs& args);

// A prior from .npy files as np.save wrote them, sent as they are (the server checks and normalises them);
// confidence_kind is "uncertainty" (UniDepthV2's) or "confidence" ([0, 1]).
Status read_npy_prior(const std::string& depth, const std::string& confidence,
                      const std::string& confidence_kind, v1::DepthPrior* out);

// A cloud from a KITTI .bin file or a PCD file with x y z intensity fields.
Result<data::PointCloud> read_cloud_file(const std::string& path);

}  // namespace i2p::client
