#include "i2p/api/convert.hpp"

#include <xxhash.h>
#if defined(__x86_64__)
#include <xxh_x86dispatch.h>  // XXH3 with the widest vector unit the CPU has (same hash values)
#endif

#include <algorithm>
#include <cmath>
#include <cstring>
#include <span>

namespace i2p::api {

namespace {

std::string size_str(int w, int h) { return std::to_string(w) + "x" + std::to_string(h); }

// XXH3-128 (xxHash) over the maps' sizes and bytes: stable across processes, machines and vector units.
struct Hasher {
  XXH3_state_t* state = XXH3_createState();
  Hasher() { XXH3_128bits_reset(state); }
  ~Hasher() { XXH3_freeState(state); }
  Hasher(const Hasher&) = delete;
  Hasher& operator=(const Hasher&) = delete;
  void bytes(const std::string& s) {
    value(s.size());
    XXH3_128bits_update(state, s.data(), s.size());
  }
  void value(std::uint64_t v) { XXH3_128bits_update(state, &v, sizeof v); }
  void map(const v1::FloatMap& m) {
    value(static_cast<std::uint64_t>(m.data_case()));
    if (m.has_raw()) {
      value(m.raw().width());
      value(m.raw().height());
      bytes(m.raw().data());
    } else if (m.has_npy()) {
      bytes(m.npy());
    }
  }
  XXH128_hash_t digest() const { return XXH3_128bits_digest(state); }
};

}  // namespace

int grpc_code(ErrorCode code) {
  // The numbers of grpc::StatusCode (grpcpp/impl/codegen/status_code_enum.h), fixed by the gRPC protocol.
  switch (code) {
    case ErrorCode::kCancelled:
      return 1;
    case ErrorCode::kInvalidArgument:
      return 3;
    case ErrorCode::kDeadlineExceeded:
      return 4;
    case ErrorCode::kNotFound:
      return 5;
    case ErrorCode::kResourceExhausted:
      return 8;
    case ErrorCode::kUnimplemented:
      return 12;
    case ErrorCode::kIoError:
    case ErrorCode::kInternal:
      return 13;
    case ErrorCode::kUnavailable:
      return 14;
    case ErrorCode::kUnauthenticated:
      return 16;
  }
  return 13;
}

std::string status_code_name(int code) {
  static const char* names[] = {
      "OK",        "CANCELLED",      "UNKNOWN",           "INVALID_ARGUMENT",   "DEADLINE_EXCEEDED",
      "NOT_FOUND", "ALREADY_EXISTS", "PERMISSION_DENIED", "RESOURCE_EXHAUSTED", "FAILED_PRECONDITION",
      "ABORTED",   "OUT_OF_RANGE",   "UNIMPLEMENTED",     "INTERNAL",           "UNAVAILABLE",
      "DATA_LOSS", "UNAUTHENTICATED"};
  return code >= 0 && code <= 16 ? names[code] : "CODE_" + std::to_string(code);
}

void to_proto(const geometry::Pose& T, v1::Pose* out) {
  const Eigen::Quaterniond& q = T.quaternion();
  out->mutable_rotation()->set_w(q.w());
  out->mutable_rotation()->set_x(q.x());
  out->mutable_rotation()->set_y(q.y());
  out->mutable_rotation()->set_z(q.z());
  out->mutable_translation_m()->set_x(T.translation_m().x());
  out->mutable_translation_m()->set_y(T.translation_m().y());
  out->mutable_translation_m()->set_z(T.translation_m().z());
  out->clear_matrix();
  const Eigen::Matrix4d M = T.matrix();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) out->add_matrix(M(r, c));
}

Result<geometry::Pose> from_proto(const v1::Pose& p, const std::string& field) {
  const auto& q = p.rotation();
  const auto& t = p.translation_m();
  const double values[] = {q.w(), q.x(), q.y(), q.z(), t.x(), t.y(), t.z()};
  for (double v : values)
    if (!std::isfinite(v)) return invalid_argument(field + ": the quaternion and translation must be finite");
  Eigen::Quaterniond quat(q.w(), q.x(), q.y(), q.z());
  if (!(quat.norm() > 1e-9))
    return invalid_argument(field + ".rotation: the quaternion is zero (identity is w = 1)");
  quat.normalize();
  return geometry::Pose(quat, Eigen::Vector3d(t.x(), t.y(), t.z()));
}

Result<Eigen::Vector3d> from_proto(const v1::Vector3& v, const std::string& field, double max_norm_m) {
  const Eigen::Vector3d p(v.x(), v.y(), v.z());
  if (!p.allFinite()) return invalid_argument(field + ": x, y and z must be finite");
  if (p.norm() > max_norm_m)
    return invalid_argument(field + ": " + std::to_string(p.norm()) + " m from the camera; at most " +
                            std::to_string(max_norm_m) + " m is accepted (metres, in the camera frame)");
  return p;
}

Result<data::ImageRgb8> decode_image(const v1::Image& image, const data::ProtocolSettings& protocol,
                                     const RequestLimits& limits) {
  switch (image.data_case()) {
    case v1::Image::kEncoded: {
      const std::string& b = image.encoded();
      if (b.empty())
        return invalid_argument("image.encoded: empty (expected the bytes of a PNG or JPEG file)");
      const std::span bytes(reinterpret_cast<const std::uint8_t*>(b.data()), b.size());
      // The size the header claims is checked before decoding: a small file cannot make the decoder allocate.
      const auto claimed = data::peek_image_size(bytes);
      if (!claimed)
        return invalid_argument(
            "image.encoded: " + std::to_string(b.size()) +
            " bytes could not be decoded as PNG or JPEG (no PNG header or JPEG frame found)");
      if (auto st = check_image_size(claimed->first, claimed->second, protocol, limits,
                                     "image.encoded (from its header)");
          !st)
        return st.error();
      auto img =
          data::decode_image(bytes, static_cast<long>(limits.max_image_width) * limits.max_image_height);
      if (!img)
        return invalid_argument("image.encoded: " + std::to_string(b.size()) +
                                " bytes could not be decoded as PNG or JPEG");
      if (img->width != claimed->first || img->height != claimed->second)
        return invalid_argument(
            "image.encoded: decoded to " + size_str(img->width, img->height) + " pixels, not the header's " +
            size_str(static_cast<int>(claimed->first), static_cast<int>(claimed->second)));
      return img;
    }
    case v1::Image::kRaw: {
      const auto& r = image.raw();
      if (auto st = check_image_size(r.width(), r.height(), protocol, limits, "image.raw"); !st)
        return st.error();
      const size_t expected = static_cast<size_t>(r.width()) * r.height() * 3;
      if (r.rgb().size() != expected)
        return invalid_argument("image.raw.rgb: " + std::to_string(r.rgb().size()) +
                                " bytes, expected width * height * 3 = " + std::to_string(expected));
      data::ImageRgb8 img;
      img.width = static_cast<int>(r.width());
      img.height = static_cast<int>(r.height());
      const auto* rgb = reinterpret_cast<const std::uint8_t*>(r.rgb().data());
      img.rgb.assign(rgb, rgb + r.rgb().size());  // one memcpy
      return img;
    }
    case v1::Image::DATA_NOT_SET:
      break;
  }
  return invalid_argument("image: missing (set image.encoded or image.raw)");
}

Result<geometry::PinholeCamera> decode_intrinsics(const v1::Intrinsics& k, int width, int height) {
  if (!(std::isfinite(k.fx()) && k.fx() > 0) || !(std::isfinite(k.fy()) && k.fy() > 0))
    return invalid_argument("intrinsics: fx and fy must be positive and finite (got fx " +
                            std::to_string(k.fx()) + ", fy " + std::to_string(k.fy()) + ")");
  if (!(std::isfinite(k.cx()) && k.cx() >= 0 && k.cx() <= width))
    return invalid_argument("intrinsics.cx: " + std::to_string(k.cx()) + " lies outside the image's width " +
                            std::to_string(width) + " px (intrinsics are given at the image's own size)");
  if (!(std::isfinite(k.cy()) && k.cy() >= 0 && k.cy() <= height))
    return invalid_argument("intrinsics.cy: " + std::to_string(k.cy()) + " lies outside the image's height " +
                            std::to_string(height) + " px (intrinsics are given at the image's own size)");
  geometry::PinholeCamera cam;
  cam.fx = k.fx();
  cam.fy = k.fy();
  cam.cx = k.cx();
  cam.cy = k.cy();
  cam.width = width;
  cam.height = height;
  return cam;
}

Result<data::PointCloud> decode_cloud(const v1::PointCloud& cloud, const RequestLimits& limits) {
  int floats = 0;
  switch (cloud.layout()) {
    case v1::POINT_LAYOUT_XYZ:
      floats = 3;
      break;
    case v1::POINT_LAYOUT_XYZI:
      floats = 4;
      break;
    default:
      return invalid_argument("cloud.layout: must be POINT_LAYOUT_XYZ or POINT_LAYOUT_XYZI (got " +
                              std::to_string(static_cast<int>(cloud.layout())) + ")");
  }
  if (cloud.data().empty()) return invalid_argument("cloud.data: empty (the point cloud has no points)");
  Eigen::AlignedBox3f box;
  auto pc = data::parse_packed_float32(cloud.data().data(), cloud.data().size(), floats, &box);
  if (!pc) {
    std::string m = pc.error().message;
    if (m.rfind("points: ", 0) == 0) m = m.substr(8);
    return invalid_argument("cloud.data: " + m);
  }
  if (pc->size() < limits.min_cloud_points)
    return invalid_argument("cloud.data: " + std::to_string(pc->size()) + " points; at least " +
                            std::to_string(limits.min_cloud_points) + " are needed to place the camera");
  // Beyond 100 km a coordinate is garbage for a LiDAR scan (and would overflow the voxel grid's keys).
  const float limit = 1e5f;
  if ((box.min().array() < -limit).any() || (box.max().array() > limit).any())
    for (Eigen::Index i = 0; i < pc->size(); ++i)
      if (pc->xyz_m.col(i).cwiseAbs().maxCoeff() > limit)
        return invalid_argument("cloud.data: point " + std::to_string(i) +
                                " lies beyond 100 km of the origin");
  const Eigen::Vector3f extent = box.sizes();
  if (static_cast<double>(extent.maxCoeff()) < limits.min_cloud_extent_m)
    return invalid_argument("cloud.data: the " + std::to_string(pc->size()) + " points span " +
                            std::to_string(extent.maxCoeff()) + " m at most; a cloud must span at least " +
                            std::to_string(limits.min_cloud_extent_m) + " m to place the camera");
  return pc;
}

Result<data::GridF> decode_map(const v1::FloatMap& map, const std::string& field) {
  switch (map.data_case()) {
    case v1::FloatMap::kRaw: {
      const auto& r = map.raw();
      if (r.width() == 0 || r.height() == 0 || r.width() > 16384 || r.height() > 16384)
        return invalid_argument(field + ".raw: width and height must be in 1..16384 (got " +
                                std::to_string(r.width()) + "x" + std::to_string(r.height()) + ")");
      const size_t expected = static_cast<size_t>(r.width()) * r.height() * sizeof(float);
      if (r.data().size() != expected)
        return invalid_argument(field + ".raw.data: " + std::to_string(r.data().size()) +
                                " bytes, expected width * height * 4 = " + std::to_string(expected));
      data::GridF g(static_cast<int>(r.width()), static_cast<int>(r.height()));
      std::memcpy(g.values.data(), r.data().data(), expected);  // little-endian hosts only
      return g;
    }
    case v1::FloatMap::kNpy: {
      const std::string& b = map.npy();
      auto arr = data::parse_npy(std::span(reinterpret_cast<const std::uint8_t*>(b.data()), b.size()),
                                 field + ".npy");
      if (!arr) return invalid_argument(arr.error().message);
      return data::grid_from_npy(*arr, field + ".npy");
    }
    case v1::FloatMap::DATA_NOT_SET:
      break;
  }
  return invalid_argument(field + ": missing (set raw or npy)");
}

Result<data::DepthPrior> decode_depth_prior(const v1::DepthPrior& prior, const std::string& field) {
  data::ConfidenceKind kind;
  switch (prior.confidence_kind()) {
    case v1::CONFIDENCE_KIND_UNIDEPTH_UNCERTAINTY:
      kind = data::ConfidenceKind::kUniDepthUncertainty;
      break;
    case v1::CONFIDENCE_KIND_NORMALIZED_CONFIDENCE:
      kind = data::ConfidenceKind::kNormalizedConfidence;
      break;
    default:
      return invalid_argument(field +
                              ".confidence_kind: must be CONFIDENCE_KIND_UNIDEPTH_UNCERTAINTY or "
                              "CONFIDENCE_KIND_NORMALIZED_CONFIDENCE (it is never guessed from the values)");
  }
  if (!prior.has_depth_m()) return invalid_argument(field + ".depth_m: missing");
  if (!prior.has_confidence())
    return invalid_argument(field + ".confidence: missing (a confidence map is required)");
  auto depth = decode_map(prior.depth_m(), field + ".depth_m");
  if (!depth) return depth.error();
  auto conf = decode_map(prior.confidence(), field + ".confidence");
  if (!conf) return conf.error();
  if (!depth->same_size(*conf))
    return invalid_argument(field + ".confidence: " + size_str(conf->width, conf->height) +
                            " but depth_m is " + size_str(depth->width, depth->height));
  return data::make_depth_prior(std::move(*depth), std::move(*conf), kind, field);
}

std::string content_key(const v1::DepthPrior& prior) {
  Hasher h;
  h.value(static_cast<std::uint64_t>(prior.confidence_kind()));
  h.map(prior.depth_m());
  h.map(prior.confidence());
  const XXH128_hash_t d = h.digest();
  char buf[40];
  std::snprintf(buf, sizeof buf, "h:%016llx%016llx", static_cast<unsigned long long>(d.high64),
                static_cast<unsigned long long>(d.low64));
  return buf;
}

void encode_depth_prior(const data::DepthPrior& prior, v1::DepthPrior* out) {
  auto put = [](const data::GridF& g, v1::FloatMap* m) {
    auto* raw = m->mutable_raw();
    raw->set_width(static_cast<std::uint32_t>(g.width));
    raw->set_height(static_cast<std::uint32_t>(g.height));
    raw->set_data(reinterpret_cast<const char*>(g.values.data()), g.values.size() * sizeof(float));
  };
  put(prior.depth_m, out->mutable_depth_m());
  put(prior.confidence, out->mutable_confidence());
  out->set_confidence_kind(v1::CONFIDENCE_KIND_NORMALIZED_CONFIDENCE);
}

v1::RegisterRequest make_request(const data::RegistrationInput& in, ImageEncoding encoding, bool with_prior,
                                 bool with_intensity) {
  v1::RegisterRequest req;
  req.set_request_id(in.id);
  if (encoding == ImageEncoding::kPng) {
    const auto png = data::encode_png(in.image);
    req.mutable_image()->set_encoded(reinterpret_cast<const char*>(png.data()), png.size());
  } else {
    auto* raw = req.mutable_image()->mutable_raw();
    raw->set_width(static_cast<std::uint32_t>(in.image.width));
    raw->set_height(static_cast<std::uint32_t>(in.image.height));
    raw->set_rgb(reinterpret_cast<const char*>(in.image.rgb.data()), in.image.rgb.size());
  }
  auto* k = req.mutable_intrinsics();
  k->set_fx(in.camera.fx);
  k->set_fy(in.camera.fy);
  k->set_cx(in.camera.cx);
  k->set_cy(in.camera.cy);
  const bool xyzi = with_intensity && in.cloud.has_intensity();
  const int per = xyzi ? 4 : 3;
  std::string packed(static_cast<size_t>(in.cloud.size()) * per * sizeof(float), '\0');
  auto* dst = reinterpret_cast<float*>(packed.data());
  for (Eigen::Index i = 0; i < in.cloud.size(); ++i) {
    for (int r = 0; r < 3; ++r) dst[i * per + r] = in.cloud.xyz_m(r, i);
    if (xyzi) dst[i * per + 3] = in.cloud.intensity[i];
  }
  req.mutable_cloud()->set_data(std::move(packed));
  req.mutable_cloud()->set_layout(xyzi ? v1::POINT_LAYOUT_XYZI : v1::POINT_LAYOUT_XYZ);
  if (with_prior && !in.prior.empty()) encode_depth_prior(*in.prior, req.mutable_depth_prior());
  if (in.T_cam_cloud_init) to_proto(*in.T_cam_cloud_init, req.mutable_initial_guess());
  if (in.scanner_origin_cam_m) {
    auto* o = req.mutable_scanner_origin_cam_m();
    o->set_x(in.scanner_origin_cam_m->x());
    o->set_y(in.scanner_origin_cam_m->y());
    o->set_z(in.scanner_origin_cam_m->z());
  }
  if (in.scanner_top_elevation_deg) req.set_scanner_top_elevation_deg(*in.scanner_top_elevation_deg);
  return req;
}

}  // namespace i2p::api
