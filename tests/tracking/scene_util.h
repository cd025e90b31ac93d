#pragma once
// A tiny analytic scene for tracking tests: the inside of a box room with a sphere and a cube,
// ray cast exactly, with a procedural texture for the RGB image.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

#include "nslslam/core/camera.h"
#include "nslslam/core/image.h"
#include "nslslam/core/se3.h"

namespace nsl::test {

struct BoxScene {
  Vec3 room_lo{-2.0, -1.2, -1.0}, room_hi{2.0, 1.3, 3.0};
  Vec3 sphere_c{0.5, 0.2, 2.0};
  double sphere_r = 0.4;
  Vec3 cube_lo{-1.2, 0.3, 1.6}, cube_hi{-0.6, 1.3, 2.4};
  bool only_back_wall = false;  // everything but the wall at z = room_hi.z removed

  // Distance along the unit ray (o, d) to the first hit, and its position; inf when none.
  double Cast(const Vec3& o, const Vec3& d, Vec3* hit) const {
    double best = std::numeric_limits<double>::infinity();
    if (only_back_wall) {
      if (d.z() > 1e-9) best = (room_hi.z() - o.z()) / d.z();
    } else {
      // Room walls from the inside: the exit distance of the box.
      for (int a = 0; a < 3; ++a) {
        if (std::abs(d[a]) < 1e-12) continue;
        const double t = ((d[a] > 0 ? room_hi[a] : room_lo[a]) - o[a]) / d[a];
        if (t > 0 && t < best) best = t;
      }
      // Sphere.
      const Vec3 oc = o - sphere_c;
      const double b = oc.dot(d), c = oc.squaredNorm() - sphere_r * sphere_r;
      const double disc = b * b - c;
      if (disc > 0) {
        const double t = -b - std::sqrt(disc);
        if (t > 0 && t < best) best = t;
      }
      // Cube (slab test).
      double t0 = 0, t1 = std::numeric_limits<double>::infinity();
      bool miss = false;
      for (int a = 0; a < 3 && !miss; ++a) {
        if (std::abs(d[a]) < 1e-12) {
          if (o[a] < cube_lo[a] || o[a] > cube_hi[a]) miss = true;
          continue;
        }
        double ta = (cube_lo[a] - o[a]) / d[a], tb = (cube_hi[a] - o[a]) / d[a];
        if (ta > tb) std::swap(ta, tb);
        t0 = std::max(t0, ta);
        t1 = std::min(t1, tb);
        if (t0 > t1) miss = true;
      }
      if (!miss && t0 > 0 && t0 < best) best = t0;
    }
    if (hit) *hit = o + best * d;
    return best;
  }

  // Random grey levels on a 3D grid of 6 cm cells: sharp edges and corners for keypoints.
  static double Texture(const Vec3& p) {
    const auto c = [](double v) { return static_cast<int64_t>(std::floor(v / 0.06)); };
    uint64_t h = static_cast<uint64_t>(c(p.x()) * 73856093LL ^ c(p.y()) * 19349663LL ^
                                       c(p.z()) * 83492791LL);
    h ^= h >> 13;
    h *= 0x5bd1e995ULL;
    h ^= h >> 15;
    return static_cast<double>(h % 1000) / 999.0;
  }

  void Render(const PinholeCamera& cam, const SE3& world_from_cam, DepthImage* depth,
              ImageRgb8* rgb = nullptr) const {
    RenderRows(
        cam, [&](int) { return world_from_cam; }, depth, rgb);
  }
  // Render with a pose per image row (a rolling shutter).
  template <typename PoseOfRow>
  void RenderRows(const PinholeCamera& cam, const PoseOfRow& world_from_cam_at_row,
                  DepthImage* depth, ImageRgb8* rgb = nullptr) const {
    depth->Reset(cam.width, cam.height, 0.0f);
    if (rgb) rgb->Reset(cam.width, cam.height);
    for (int y = 0; y < cam.height; ++y) {
      const SE3 world_from_cam = world_from_cam_at_row(y);
      const Mat3 R = world_from_cam.Rotation();
      const Vec3 o = world_from_cam.Translation();
      for (int x = 0; x < cam.width; ++x) {
        const Vec3 ray_cam = cam.Backproject(x, y, 1.0);
        const Vec3 d = (R * ray_cam).normalized();
        Vec3 hit;
        const double t = Cast(o, d, &hit);
        if (!std::isfinite(t)) continue;
        // Depth along the optical axis.
        (*depth)(x, y) = static_cast<float>(t / ray_cam.norm());
        if (rgb) {
          const uint8_t g = static_cast<uint8_t>(std::clamp(Texture(hit) * 255.0, 0.0, 255.0));
          (*rgb)(x, y) = Rgb8{g, static_cast<uint8_t>(255 - g), g};
        }
      }
    }
  }
};

}  // namespace nsl::test
