#include "i2p/service/request_prep.hpp"

#include <cctype>
#include <cmath>
#include <cstdio>
#include <string>

#include "i2p/api/convert.hpp"
#include "i2p/common/hash.hpp"
#include "i2p/common/text.hpp"
#include "i2p/data/point_cloud.hpp"
#include "i2p/data/random.hpp"

namespace i2p::service {

namespace {

Result<data::DepthPrior> prepare_prior(data::DepthPrior prior, const data::ProtocolSettings& s) {
  if (at_input_size(prior.width(), prior.height(), s)) return prior;
  data::Rng unused(0);
  auto win = data::view_window(prior.width(), prior.height(), s, data::CropMode::kCentre, unused);
  if (!win) return win.error();
  const bool same = win->resized_width == prior.width() && win->resized_height == prior.height();
  return data::crop_prior(same ? prior : data::resize_prior(prior, win->resized_width, win->resized_height),
                          win->x0, win->y0, s.crop_width, s.crop_height);
}

}  // namespace

Result<DecodedRequest> decode_request(const v1::RegisterRequest& r, const data::ProtocolSettings& s,
                                      const api::RequestLimits& limits) {
  DecodedRequest d;
  auto image = api::decode_image(r.image(), s, limits);
  if (!image) return image.error();
  d.image = std::move(*image);
  if (!r.has_intrinsics())
    return invalid_argument("intrinsics: missing (fx, fy, cx, cy at the image's size)");
  auto camera = api::decode_intrinsics(r.intrinsics(), d.image.width, d.image.height);
  if (!camera) return camera.error();
  d.camera = *camera;
  if (!r.has_cloud()) return invalid_argument("cloud: missing");
  auto cloud = api::decode_cloud(r.cloud(), limits);
  if (!cloud) return cloud.error();
  d.cloud = std::move(*cloud);
  if (r.has_initial_guess()) {
    auto init = api::from_proto(r.initial_guess(), "initial_guess");
    if (!init) return init.error();
    d.T_cam_cloud_init = *init;
  }
  if (r.has_scanner_origin_cam_m()) {
    auto origin =
        api::from_proto(r.scanner_origin_cam_m(), "scanner_origin_cam_m", limits.max_scanner_offset_m);
    if (!origin) return origin.error();
    d.scanner_origin_cam_m = *origin;
  }
  if (r.has_scanner_top_elevation_deg()) {
    const double e = r.scanner_top_elevation_deg();
    if (!std::isfinite(e) || std::abs(e) > limits.max_scanner_elevation_deg) {
      char text[96];
      std::snprintf(text, sizeof text, "scanner_top_elevation_deg: %.2f degrees is not within -+%.0f", e,
                    limits.max_scanner_elevation_deg);
      return invalid_argument(text);
    }
    d.scanner_top_elevation_deg = e;
  }
  return d;
}

Status check_key(const std::string& key, const std::string& field, const api::RequestLimits& limits) {
  if (key.empty()) return invalid_argument(field + ": empty");
  if (auto st = api::check_length(key, limits.max_key_chars, field); !st) return st;
  if (key[0] == '.') return invalid_argument(field + " " + excerpt(key) + ": must not start with '.'");
  for (char c : key)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-' || c == ':'))
      return invalid_argument(field + " " + excerpt(key) + ": only letters, digits and . _ - : are allowed");
  return {};
}

Result<CachedPriorPtr> cached_prior(data::DepthPrior prior, const data::ProtocolSettings& s,
                                    const std::string& field) {
  auto e = std::make_shared<CachedPrior>();
  e->source_width = prior.width();
  e->source_height = prior.height();
  auto prepared = prepare_prior(std::move(prior), s);
  if (!prepared) return Error{prepared.error().code, field + ": " + prepared.error().message};
  e->prior = std::move(*prepared);
  return CachedPriorPtr(e);
}

Result<data::RegistrationInput> prepare_input(DecodedRequest d, const CachedPriorPtr& prior,
                                              const data::ProtocolSettings& s,
                                              const api::RequestLimits& limits, const std::string& id) {
  data::RegistrationInput in;
  in.id = id;
  in.T_cam_cloud_init = d.T_cam_cloud_init;
  in.scanner_origin_cam_m = d.scanner_origin_cam_m;
  in.scanner_top_elevation_deg = d.scanner_top_elevation_deg;
  if (at_input_size(d.image.width, d.image.height, s)) {
    in.image = std::move(d.image);
    in.camera = d.camera;
  } else {
    data::Rng rng(0);
    auto view = data::prepare_view(d.image, d.camera, data::DepthPrior{}, s, data::CropMode::kCentre, rng);
    if (!view) return invalid_argument("image: " + view.error().message);
    in.image = std::move(view->image);
    in.camera = view->camera;
  }
  // Shared with the cache entry, not copied (the entry lives while any request holds it).
  if (prior) in.prior = data::SharedDepthPrior(std::shared_ptr<const data::DepthPrior>(prior, &prior->prior));
  if (d.cloud.size() == s.num_points) {
    in.cloud = std::move(d.cloud);
  } else {
    data::Rng rng(fnv1a_64(id));  // the request id: the seed of its point sample
    const data::PointCloud vox = s.voxel_m > 0 ? data::voxel_downsample(d.cloud, s.voxel_m) : d.cloud;
    if (vox.size() < limits.min_cloud_voxels)
      return invalid_argument("cloud.data: the " + std::to_string(d.cloud.size()) + " points occupy " +
                              std::to_string(vox.size()) + " voxels of " + std::to_string(s.voxel_m) +
                              " m; at least " + std::to_string(limits.min_cloud_voxels) +
                              " distinct ones are needed to place the camera");
    in.cloud = data::sample_points(vox, s.num_points, rng);
  }
  return in;
}

}  // namespace i2p::service
