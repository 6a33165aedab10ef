#include "i2p/api/limits.hpp"

#include <cmath>

namespace i2p::api {

RequestLimits request_limits(const data::ProtocolSettings& p) {
  RequestLimits l;
  // The smallest source whose resize (rounded like cv2.resize) still covers the crop.
  l.min_image_width = static_cast<int>(std::ceil((p.crop_width - 0.5) / p.image_scale));
  l.min_image_height = static_cast<int>(std::ceil((p.crop_height - 0.5) / p.image_scale));
  l.max_image_width = static_cast<int>(std::ceil(l.max_image_side_factor * p.crop_width / p.image_scale));
  l.max_image_height = static_cast<int>(std::ceil(l.max_image_side_factor * p.crop_height / p.image_scale));
  return l;
}

void to_proto(const RequestLimits& l, v1::RequestLimits* out) {
  out->set_max_request_id_chars(static_cast<std::uint32_t>(l.max_request_id_chars));
  out->set_max_engine_name_chars(static_cast<std::uint32_t>(l.max_engine_name_chars));
  out->set_max_key_chars(static_cast<std::uint32_t>(l.max_key_chars));
  out->set_max_echo_chars(static_cast<std::uint32_t>(l.max_echo_chars));
  out->set_max_npy_header_bytes(static_cast<std::uint32_t>(l.max_npy_header_bytes));
  out->set_min_image_width(static_cast<std::uint32_t>(l.min_image_width));
  out->set_min_image_height(static_cast<std::uint32_t>(l.min_image_height));
  out->set_max_image_width(static_cast<std::uint32_t>(l.max_image_width));
  out->set_max_image_height(static_cast<std::uint32_t>(l.max_image_height));
  out->set_min_cloud_points(static_cast<std::uint32_t>(l.min_cloud_points));
  out->set_min_cloud_extent_m(l.min_cloud_extent_m);
  out->set_min_cloud_voxels(static_cast<std::uint32_t>(l.min_cloud_voxels));
  out->set_max_prior_depth_m(data::kMaxPriorDepthM);
  out->set_min_prior_usable_fraction(data::kMinPriorUsableFraction);
  out->set_max_scanner_offset_m(l.max_scanner_offset_m);
  out->set_max_scanner_elevation_deg(l.max_scanner_elevation_deg);
}

Status check_image_size(long w, long h, const data::ProtocolSettings& p, const RequestLimits& l,
                        const std::string& field) {
  if (w == p.crop_width && h == p.crop_height) return {};
  const std::string size = std::to_string(w) + "x" + std::to_string(h);
  if (w <= 0 || h <= 0)
    return invalid_argument(field + ": " + size + " pixels (width and height must be positive)");
  if (w > l.max_image_width || h > l.max_image_height)
    return invalid_argument(field + ": " + size + " pixels; this server accepts at most " +
                            std::to_string(l.max_image_width) + "x" + std::to_string(l.max_image_height) +
                            " (" + std::to_string(l.max_image_side_factor) + "x what its " +
                            std::to_string(p.crop_width) + "x" + std::to_string(p.crop_height) +
                            " input at image scale " + std::to_string(p.image_scale) + " needs)");
  if (w < l.min_image_width || h < l.min_image_height)
    return invalid_argument(field + ": " + size + " pixels, scaled by " + std::to_string(p.image_scale) +
                            ", is smaller than the server's " + std::to_string(p.crop_width) + "x" +
                            std::to_string(p.crop_height) + " input (send at least " +
                            std::to_string(l.min_image_width) + "x" + std::to_string(l.min_image_height) +
                            ", or exactly the input size)");
  return {};
}

Status check_length(const std::string& value, std::size_t max_chars, const std::string& field) {
  if (value.size() <= max_chars) return {};
  return invalid_argument(field + ": " + std::to_string(value.size()) + " characters, at most " +
                          std::to_string(max_chars) + " are accepted (" + excerpt(value, 40) + ")");
}

}  // namespace i2p::api
