#include "i2p/data/protocol.hpp"

namespace i2p::data {

Status ProtocolSettings::validate() const {
  if (!(image_scale > 0 && image_scale <= 4)) return invalid_argument("image_scale must be in (0, 4]");
  if (crop_width <= 0 || crop_height <= 0) return invalid_argument("crop size must be positive");
  if (!(voxel_m >= 0)) return invalid_argument("voxel_m must be >= 0");
  if (num_points <= 0) return invalid_argument("num_points must be positive");
  if (!(max_translation_m >= 0) || !(max_yaw_rad >= 0))
    return invalid_argument("perturbation ranges must be >= 0");
  return {};
}

Result<ProtocolSettings> protocol_by_name(const std::string& name) {
  if (name == "kitti") return ProtocolSettings::kitti();
  if (name == "nuscenes") return ProtocolSettings::nuscenes();
  return invalid_argument("protocol '" + name.substr(0, 32) + "' is unknown (expected kitti or nuscenes)");
}

ProtocolFrame make_protocol_frame(std::string id, ImageRgb8 image, const geometry::PinholeCamera& camera,
                                  DepthPrior prior, const PointCloud& cloud_cam,
                                  const ProtocolSettings& settings) {
  ProtocolFrame f;
  f.id = std::move(id);
  f.image = std::move(image);
  f.camera = camera;
  f.prior = std::move(prior);
  f.cloud_cam_voxelised = settings.voxel_m > 0 ? voxel_downsample(cloud_cam, settings.voxel_m) : cloud_cam;
  return f;
}

Result<ViewWindow> view_window(int width, int height, const ProtocolSettings& s, CropMode mode, Rng& rng) {
  // Rounded like cv2.resize(img, (round(W * 0.5), round(H * 0.5))): 1242x375 -> 621x188.
  ViewWindow v;
  v.resized_width = static_cast<int>(std::lround(width * s.image_scale));
  v.resized_height = static_cast<int>(std::lround(height * s.image_scale));
  if (v.resized_width < s.crop_width || v.resized_height < s.crop_height)
    return invalid_argument("image " + std::to_string(width) + "x" + std::to_string(height) + " scaled by " +
                            std::to_string(s.image_scale) + " is smaller than the " +
                            std::to_string(s.crop_width) + "x" + std::to_string(s.crop_height) + " crop");
  if (mode == CropMode::kCentre) {
    v.x0 = (v.resized_width - s.crop_width) / 2;
    v.y0 = (v.resized_height - s.crop_height) / 2;
  } else {
    v.x0 = static_cast<int>(rng.index(static_cast<std::uint64_t>(v.resized_width - s.crop_width + 1)));
    v.y0 = static_cast<int>(rng.index(static_cast<std::uint64_t>(v.resized_height - s.crop_height + 1)));
  }
  return v;
}

Result<PreparedView> prepare_view(const ImageRgb8& image, const geometry::PinholeCamera& camera,
                                  const DepthPrior& prior, const ProtocolSettings& s, CropMode mode,
                                  Rng& rng) {
  if (!prior.empty() && (prior.width() != image.width || prior.height() != image.height))
    return invalid_argument("depth prior is " + std::to_string(prior.width()) + "x" +
                            std::to_string(prior.height()) + " but the image is " +
                            std::to_string(image.width) + "x" + std::to_string(image.height));
  auto win = view_window(image.width, image.height, s, mode, rng);
  if (!win) return win.error();
  const int w = win->resized_width, h = win->resized_height;
  PreparedView v;
  v.crop_x0 = win->x0;
  v.crop_y0 = win->y0;
  const bool same = w == image.width && h == image.height;
  v.image =
      crop_image(same ? image : resize_image(image, w, h), v.crop_x0, v.crop_y0, s.crop_width, s.crop_height);
  v.camera = camera.scaled_to(w, h).cropped(v.crop_x0, v.crop_y0, s.crop_width, s.crop_height);
  if (!prior.empty())
    v.prior = crop_prior(same ? prior : resize_prior(prior, w, h), v.crop_x0, v.crop_y0, s.crop_width,
                         s.crop_height);
  return v;
}

geometry::Pose random_perturbation(const ProtocolSettings& s, Rng& rng) {
  const double tx = rng.uniform(-s.max_translation_m, s.max_translation_m);
  const double tz = rng.uniform(-s.max_translation_m, s.max_translation_m);
  const double yaw = rng.uniform(-s.max_yaw_rad, s.max_yaw_rad);
  return geometry::Pose::from_yaw_y(yaw, {tx, 0.0, tz});
}

Result<Sample> make_sample(const ProtocolFrame& frame, const ProtocolSettings& settings, CropMode mode,
                           std::uint64_t seed) {
  if (auto st = settings.validate(); !st) return st.error();
  if (frame.cloud_cam_voxelised.size() == 0)
    return invalid_argument("frame " + frame.id + ": the point cloud is empty");
  Rng rng(seed);
  auto view = prepare_view(frame.image, frame.camera, frame.prior, settings, mode, rng);
  if (!view) return Error{view.error().code, "frame " + frame.id + ": " + view.error().message};
  const PointCloud cloud_cam = sample_points(frame.cloud_cam_voxelised, settings.num_points, rng);
  const geometry::Pose P = random_perturbation(settings, rng);

  Sample s;
  s.frame_id = frame.id;
  s.input.image = std::move(view->image);
  s.input.camera = view->camera;
  s.input.prior = std::move(view->prior);
  s.input.cloud.xyz_m = P.apply(cloud_cam.xyz_m);
  s.input.cloud.intensity = cloud_cam.intensity;
  s.input.scanner_origin_cam_m = frame.scanner_origin_cam_m;
  s.input.scanner_top_elevation_deg = frame.scanner_top_elevation_deg;
  s.diagnostics = frame.diagnostics;
  s.T_cam_cloud_gt = P.inverse();
  return s;
}

}  // namespace i2p::data
