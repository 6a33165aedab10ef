#include "i2p/synth/scene.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace i2p::synth {

namespace {

constexpr float kEps = 1e-4f;

bool hit_box(const Primitive& p, const Ray& r, float t_max, Hit& h) {
  // Into the box's frame: rotate by -yaw about z.
  const Eigen::Vector3f o = r.origin - p.center;
  const Eigen::Vector3f lo(p.cos_yaw * o.x() + p.sin_yaw * o.y(), -p.sin_yaw * o.x() + p.cos_yaw * o.y(),
                           o.z());
  const Eigen::Vector3f ld(p.cos_yaw * r.dir.x() + p.sin_yaw * r.dir.y(),
                           -p.sin_yaw * r.dir.x() + p.cos_yaw * r.dir.y(), r.dir.z());
  float t0 = kEps, t1 = t_max;
  int axis = -1;
  float sign = 0;
  for (int a = 0; a < 3; ++a) {
    if (std::abs(ld[a]) < 1e-12f) {
      if (std::abs(lo[a]) > p.half[a]) return false;
      continue;
    }
    const float inv = 1.0f / ld[a];
    float ta = (-p.half[a] - lo[a]) * inv, tb = (p.half[a] - lo[a]) * inv;
    float s = -1;
    if (ta > tb) {
      std::swap(ta, tb);
      s = 1;
    }
    if (ta > t0) {
      t0 = ta;
      axis = a;
      sign = s;
    }
    t1 = std::min(t1, tb);
    if (t0 > t1) return false;
  }
  if (axis < 0) return false;  // origin inside the box
  h.t = t0;
  Eigen::Vector3f ln = Eigen::Vector3f::Zero();
  ln[axis] = sign;
  h.normal = Eigen::Vector3f(p.cos_yaw * ln.x() - p.sin_yaw * ln.y(), p.sin_yaw * ln.x() + p.cos_yaw * ln.y(),
                             ln.z());
  const Eigen::Vector3f lp = lo + t0 * ld;
  h.face_uv = Eigen::Vector2f(axis == 0 ? lp.y() : lp.x(), lp.z() + p.center.z());
  h.material = p.material;
  return true;
}

bool hit_cylinder(const Primitive& p, const Ray& r, float t_max, Hit& h) {
  const float ox = r.origin.x() - p.center.x(), oy = r.origin.y() - p.center.y();
  const float rad = p.half.x(), z0 = p.center.z() - p.half.z(), z1 = p.center.z() + p.half.z();
  float best = t_max;
  bool found = false;
  const float a = r.dir.x() * r.dir.x() + r.dir.y() * r.dir.y();
  if (a > 1e-12f) {
    const float b = ox * r.dir.x() + oy * r.dir.y(), c = ox * ox + oy * oy - rad * rad;
    const float disc = b * b - a * c;
    if (disc >= 0) {
      const float t = (-b - std::sqrt(disc)) / a;
      const float z = r.origin.z() + t * r.dir.z();
      if (t > kEps && t < best && z >= z0 && z <= z1) {
        best = t;
        found = true;
        h.normal = Eigen::Vector3f(ox + t * r.dir.x(), oy + t * r.dir.y(), 0) / rad;
        h.face_uv = Eigen::Vector2f(rad * std::atan2(h.normal.y(), h.normal.x()), z);
      }
    }
  }
  if (std::abs(r.dir.z()) > 1e-12f) {  // top cap
    const float t = (z1 - r.origin.z()) / r.dir.z();
    const float x = ox + t * r.dir.x(), y = oy + t * r.dir.y();
    if (t > kEps && t < best && x * x + y * y <= rad * rad) {
      best = t;
      found = true;
      h.normal = Eigen::Vector3f(0, 0, r.dir.z() < 0 ? 1.0f : -1.0f);
      h.face_uv = Eigen::Vector2f(x, y);
    }
  }
  if (!found) return false;
  h.t = best;
  h.material = p.material;
  return true;
}

bool hit_ellipsoid(const Primitive& p, const Ray& r, float t_max, Hit& h) {
  const Eigen::Vector3f o = (r.origin - p.center).cwiseQuotient(p.half), d = r.dir.cwiseQuotient(p.half);
  const float a = d.squaredNorm(), b = o.dot(d), c = o.squaredNorm() - 1;
  const float disc = b * b - a * c;
  if (disc < 0) return false;
  const float t = (-b - std::sqrt(disc)) / a;
  if (!(t > kEps && t < t_max)) return false;
  h.t = t;
  const Eigen::Vector3f q = o + t * d;
  h.normal = q.cwiseQuotient(p.half).normalized();
  h.face_uv = Eigen::Vector2f(q.x() * p.half.x() + q.y() * p.half.y(), q.z() * p.half.z());
  h.material = p.material;
  return true;
}

bool hit_primitive(const Primitive& p, const Ray& r, float t_max, Hit& h) {
  switch (p.kind) {
    case Primitive::Kind::kBox:
      return hit_box(p, r, t_max, h);
    case Primitive::Kind::kCylinder:
      return hit_cylinder(p, r, t_max, h);
    case Primitive::Kind::kEllipsoid:
      return hit_ellipsoid(p, r, t_max, h);
  }
  return false;
}

int ground_material(const GroundLayout& g, float x, float y) {
  y -= g.road_centre_y_m;
  const float ay = std::abs(y);
  const bool main_road = ay < g.road_half_width_m;
  const bool cross = g.has_junction && std::abs(x - g.junction_x_m) < g.junction_half_width_m;
  if (!main_road && !cross) return g.grass;
  if (main_road && !cross) {
    if (ay < g.median_half_width_m) return g.grass;
    for (const LaneLine& line : g.lines)
      if (std::abs(y - line.offset_m) < line.half_width_m &&
          (line.dash_period_m <= 0 || std::fmod(std::abs(x) + 100.0f, line.dash_period_m) < line.dash_on_m))
        return g.marking;
  }
  return g.road;
}

}  // namespace

void Scene::build(float cell_m, float half_extent_m) {
  cell_m_ = cell_m;
  origin_m_ = -half_extent_m;
  cells_ = static_cast<int>(std::ceil(2 * half_extent_m / cell_m));
  grid_.assign(static_cast<size_t>(cells_) * cells_, {});
  for (size_t i = 0; i < primitives.size(); ++i) {
    const Primitive& p = primitives[i];
    float ex = p.half.x(), ey = p.half.y();
    if (p.kind == Primitive::Kind::kBox) {  // xy bounding box of the yawed rectangle
      ex = std::abs(p.cos_yaw) * p.half.x() + std::abs(p.sin_yaw) * p.half.y();
      ey = std::abs(p.sin_yaw) * p.half.x() + std::abs(p.cos_yaw) * p.half.y();
    }
    auto cell = [&](float v) {
      return std::clamp(static_cast<int>(std::floor((v - origin_m_) / cell_m_)), 0, cells_ - 1);
    };
    for (int iy = cell(p.center.y() - ey); iy <= cell(p.center.y() + ey); ++iy)
      for (int ix = cell(p.center.x() - ex); ix <= cell(p.center.x() + ex); ++ix)
        grid_[static_cast<size_t>(iy) * cells_ + ix].push_back(static_cast<int>(i));
  }
}

template <bool kAnyHit>
bool Scene::trace(const Ray& r, float t_max, Hit* hit) const {
  // Rays escape above max_height_m; the ground bounds everything below.
  if (r.dir.z() > 0) {
    if (r.origin.z() >= max_height_m) return false;
    t_max = std::min(t_max, (max_height_m - r.origin.z()) / r.dir.z());
  }
  bool found = false;
  float best = t_max;
  Hit h;
  if (r.dir.z() < 0 && r.origin.z() > 0) {
    const float t = -r.origin.z() / r.dir.z();
    if (t > kEps && t < best) {
      if (kAnyHit) return true;
      best = t;
      found = true;
      hit->t = t;
      hit->normal = Eigen::Vector3f::UnitZ();
      const Eigen::Vector3f p = r.origin + t * r.dir;
      hit->face_uv = p.head<2>();
      hit->material = ground_material(ground, p.x(), p.y());
    }
  }
  // Mailbox: a primitive spanning several cells is tested once per ray.
  thread_local std::vector<std::uint32_t> stamp;
  thread_local std::uint32_t ray_id = 0;
  if (stamp.size() < primitives.size()) stamp.assign(primitives.size(), 0);
  if (++ray_id == 0) {
    std::fill(stamp.begin(), stamp.end(), 0);
    ray_id = 1;
  }

  // 2D DDA over the grid (Amanatides & Woo, 1987).
  const float fx = (r.origin.x() - origin_m_) / cell_m_, fy = (r.origin.y() - origin_m_) / cell_m_;
  int ix = static_cast<int>(std::floor(fx)), iy = static_cast<int>(std::floor(fy));
  if (ix < 0 || iy < 0 || ix >= cells_ || iy >= cells_) return found;
  const float inf = std::numeric_limits<float>::infinity();
  const int sx = r.dir.x() > 0 ? 1 : -1, sy = r.dir.y() > 0 ? 1 : -1;
  const float dtx = std::abs(r.dir.x()) > 1e-12f ? cell_m_ / std::abs(r.dir.x()) : inf;
  const float dty = std::abs(r.dir.y()) > 1e-12f ? cell_m_ / std::abs(r.dir.y()) : inf;
  float tx = std::abs(r.dir.x()) > 1e-12f
                 ? ((sx > 0 ? (static_cast<float>(ix + 1) - fx) : (fx - static_cast<float>(ix))) * dtx)
                 : inf;
  float ty = std::abs(r.dir.y()) > 1e-12f
                 ? ((sy > 0 ? (static_cast<float>(iy + 1) - fy) : (fy - static_cast<float>(iy))) * dty)
                 : inf;
  float t_entry = 0;
  while (t_entry < best) {
    for (int idx : grid_[static_cast<size_t>(iy) * cells_ + ix]) {
      if (stamp[static_cast<size_t>(idx)] == ray_id) continue;
      stamp[static_cast<size_t>(idx)] = ray_id;
      if (hit_primitive(primitives[static_cast<size_t>(idx)], r, best, h)) {
        if (kAnyHit) return true;
        best = h.t;
        found = true;
        *hit = h;
      }
    }
    const float t_exit = std::min(tx, ty);
    if (best <= t_exit) break;
    t_entry = t_exit;
    if (tx < ty) {
      ix += sx;
      tx += dtx;
    } else {
      iy += sy;
      ty += dty;
    }
    if (ix < 0 || iy < 0 || ix >= cells_ || iy >= cells_) break;
  }
  if (found && !kAnyHit) hit->point = r.origin + hit->t * r.dir;
  return found;
}

bool Scene::intersect(const Ray& ray, float t_max, Hit& hit) const { return trace<false>(ray, t_max, &hit); }
bool Scene::occluded(const Ray& ray, float t_max) const { return trace<true>(ray, t_max, nullptr); }

}  // namespace i2p::synth
