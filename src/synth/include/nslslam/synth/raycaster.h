#pragma once
// Ray casting of a Scene with Embree 3 (the only file that sees Embree is raycaster.cc).

#include <cstdint>
#include <memory>
#include <vector>

#include "nslslam/core/camera.h"
#include "nslslam/core/image.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/synth/scene.h"

namespace nsl::synth {

// Per-pixel result of casting one ray through each pixel centre of a camera.
struct GBuffer {
  DepthImage depth;         // z along the optical axis (m), 0 = no hit
  Image<int32_t> triangle;  // hit triangle, -1 = none
  Image<Vec3f> albedo;      // linear RGB albedo at the hit
  Image<Vec3f> normal;      // world-frame unit normal facing the camera
  Image<Vec3f> point;       // world-frame hit point
};

class RayCaster {
 public:
  // Builds the acceleration structure; throws nsl::Error for an invalid scene or an Embree error.
  explicit RayCaster(const Scene& scene);
  ~RayCaster();
  RayCaster(const RayCaster&) = delete;
  RayCaster& operator=(const RayCaster&) = delete;

  const Scene& scene() const { return scene_; }

  // Casts a ray through every pixel centre of `camera` posed at world_from_cam. Without
  // `with_albedo` the albedo stays zero: the procedural textures are most of a render's cost, and
  // geometry-only renders (motion-blur sub-frames) do not need them.
  GBuffer Render(const PinholeCamera& camera, const SE3& world_from_cam, ThreadPool& pool,
                 bool with_albedo = true) const;
  // The same render into `out`, filling only the images named in `parts` (RenderParts), every
  // pixel of them (a miss gets the values Render gives it). An image that already has the
  // camera's size is overwritten in place (repeated renders allocate nothing); the others in
  // `out` are left as they are. Each filled pixel equals Render's.
  enum RenderParts : unsigned {
    kDepth = 1u,
    kTriangle = 2u,
    kPoint = 4u,
    kNormal = 8u,
    kAlbedo = 16u,
    kAllParts = 31u,
  };
  void RenderInto(const PinholeCamera& camera, const SE3& world_from_cam, ThreadPool& pool,
                  unsigned parts, GBuffer* out) const;
  // RenderInto with a pose per image row (a rolling shutter: row y is exposed at its own time):
  // world_from_cam_rows has camera.height entries. Equal poses give RenderInto's bytes.
  void RenderRowsInto(const PinholeCamera& camera, const std::vector<SE3>& world_from_cam_rows,
                      ThreadPool& pool, unsigned parts, GBuffer* out) const;
  // Distance along the unit direction to the first hit, or +inf.
  float Cast(const Vec3f& origin, const Vec3f& unit_dir, int32_t* triangle = nullptr) const;
  // True when the open segment between a and b hits the scene (shrunk by `eps` at both ends).
  bool Occluded(const Vec3f& a, const Vec3f& b, float eps = 1e-3f) const;
  // Occluded(a, b[i], eps) for the n segments from one point a, traced in coherent packets of 16
  // (shadow rays towards a light or projector): occluded[i] = 1 or 0.
  void OccludedFrom(const Vec3f& a, const Vec3f* b, int n, float eps, uint8_t* occluded) const;

 private:
  struct Impl;
  const Scene& scene_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace nsl::synth
