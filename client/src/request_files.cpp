#include "i2p/client/request_files.hpp"

#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <cstdio>
#include <filesystem>

#include "i2p/common/file.hpp"
#include "i2p/data/kitti.hpp"
#include "i2p/geometry/axes.hpp"

namespace i2p::client {

namespace {

// The camera from --calib (with the scanner's origin when --scanner-origin is "calib") or --intrinsics.
Status read_camera(const FileRequestArgs& a, int width, int height, geometry::PinholeCamera* camera,
                   std::optional<Eigen::Vector3d>* scanner_origin) {
  if (a.scanner_origin == "calib" && a.calib.empty())
    return invalid_argument("--scanner-origin calib needs --calib");
  if (!a.calib.empty()) {
    auto text = read_file(a.calib, "--calib");
    if (!text) return text.error();
    auto cal = data::parse_object_calibration(*text, a.calib);
    if (!cal) cal = data::parse_odometry_calibration(*text, a.calib);
    if (!cal) return cal.error();
    *camera = {cal->K(0, 0), cal->K(1, 1), cal->K(0, 2), cal->K(1, 2), width, height};
    if (a.scanner_origin == "calib") *scanner_origin = cal->T_cam2_velo.translation_m();
  } else if (!a.intrinsics.empty()) {
    double k[4];
    char tail = 0;
    if (std::sscanf(a.intrinsics.c_str(), "%lf,%lf,%lf,%lf%c", &k[0], &k[1], &k[2], &k[3], &tail) != 4)
      return invalid_argument("--intrinsics: expected fx,fy,cx,cy");
    *camera = {k[0], k[1], k[2], k[3], width, height};
  } else {
    return invalid_argument("give --calib or --intrinsics with --image");
  }
  if (!a.scanner_origin.empty() && a.scanner_origin != "calib") {
    double o[3];
    char tail = 0;
    if (std::sscanf(a.scanner_origin.c_str(), "%lf,%lf,%lf%c", &o[0], &o[1], &o[2], &tail) != 3)
      return invalid_argument("--scanner-origin: expected x,y,z (metres, camera frame) or calib");
    *scanner_origin = Eigen::Vector3d(o[0], o[1], o[2]);
  }
  return {};
}

}  // namespace

Status read_npy_prior(const std::string& depth_path, const std::string& confidence_path,
                      const std::string& kind, v1::DepthPrior* p) {
  if (confidence_path.empty()) return invalid_argument("--confidence is required with --depth");
  if (kind != "uncertainty" && kind != "confidence")
    return invalid_argument("--confidence-kind: expected uncertainty or confidence");
  auto depth = read_file(depth_path, "--depth");
  if (!depth) return depth.error();
  auto confidence = read_file(confidence_path, "--confidence");
  if (!confidence) return confidence.error();
  p->mutable_depth_m()->set_npy(std::move(*depth));
  p->mutable_confidence()->set_npy(std::move(*confidence));
  p->set_confidence_kind(kind == "confidence" ? v1::CONFIDENCE_KIND_NORMALIZED_CONFIDENCE
                                              : v1::CONFIDENCE_KIND_UNIDEPTH_UNCERTAINTY);
  return {};
}

Result<data::PointCloud> read_cloud_file(const std::string& path) {
  if (!std::filesystem::is_regular_file(path)) return not_found("--cloud " + path + ": cannot be read");
  if (path.size() > 4 && path.substr(path.size() - 4) == ".pcd") {
    pcl::PointCloud<pcl::PointXYZI> pc;
    if (pcl::io::loadPCDFile(path, pc) != 0) return io_error(path + ": not a readable PCD file");
    data::PointCloud c;
    c.xyz_m.resize(3, static_cast<Eigen::Index>(pc.size()));
    c.intensity.resize(static_cast<Eigen::Index>(pc.size()));
    for (size_t i = 0; i < pc.size(); ++i) {
      c.xyz_m.col(static_cast<Eigen::Index>(i)) << pc[i].x, pc[i].y, pc[i].z;
      c.intensity[static_cast<Eigen::Index>(i)] = pc[i].intensity;
    }
    return c;
  }
  return data::read_kitti_bin(path);
}

Result<FileRequest> request_from_files(const FileRequestArgs& a) {
  if (a.cloud.empty()) return invalid_argument("--cloud is required with --image");
  if (a.cloud_axes != "camera" && a.cloud_axes != "lidar")
    return invalid_argument("--cloud-axes: expected camera or lidar");
  FileRequest out;
  auto image = data::read_image(a.image);
  if (!image) return image.error();
  out.image = std::move(*image);
  auto cloud = read_cloud_file(a.cloud);
  if (!cloud) return cloud.error();
  out.cloud = std::move(*cloud);
  std::optional<Eigen::Vector3d> scanner_origin;
  if (auto st = read_camera(a, out.image.width, out.image.height, &out.camera, &scanner_origin); !st)
    return st.error();

  data::RegistrationInput in;
  in.id = "cli";
  in.image = out.image;
  in.camera = out.camera;
  in.cloud = out.cloud;
  in.scanner_origin_cam_m = scanner_origin;
  in.scanner_top_elevation_deg = a.scanner_top_deg;
  if (a.cloud_axes == "lidar") {
    // A LiDAR-style frame is turned into camera axes before sending and the pose composed back, so
    // T_cam_cloud still refers to the file's frame.
    out.T_sent_file = geometry::Pose(geometry::R_camaxes_lidar(), Eigen::Vector3d::Zero());
    in.cloud.xyz_m = out.T_sent_file.apply(out.cloud.xyz_m);
  }
  out.request = api::make_request(in, a.encoding, false);
  if (!a.depth.empty())
    if (auto st = read_npy_prior(a.depth, a.confidence, a.confidence_kind, out.request.mutable_depth_prior());
        !st)
      return st.error();
  return out;
}

}  // namespace i2p::client
