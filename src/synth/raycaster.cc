#include "nslslam/synth/raycaster.h"

#include <embree3/rtcore.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "nslslam/core/error.h"

namespace nsl::synth {

struct RayCaster::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  std::vector<Vec3f> normals;  // per triangle
  ~Impl() {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
  }
};

namespace {
void CheckDevice(RTCDevice device, const char* what) {
  const RTCError err = rtcGetDeviceError(device);
  Require(err == RTC_ERROR_NONE, "Embree error ", static_cast<int>(err), " in ", what);
}
}  // namespace

RayCaster::RayCaster(const Scene& scene) : scene_(scene), impl_(std::make_unique<Impl>()) {
  scene_.Validate();
  impl_->device = rtcNewDevice("verbose=0");
  Require(impl_->device != nullptr, "Embree: cannot create a device");
  impl_->scene = rtcNewScene(impl_->device);
  rtcSetSceneBuildQuality(impl_->scene, RTC_BUILD_QUALITY_HIGH);
  RTCGeometry geom = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0,
                                                        RTC_FORMAT_FLOAT3, 3 * sizeof(float),
                                                        scene_.vertices.size()));
  auto* t = static_cast<uint32_t*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0,
                                                           RTC_FORMAT_UINT3, 3 * sizeof(uint32_t),
                                                           scene_.triangles.size()));
  CheckDevice(impl_->device, "buffer allocation");
  for (size_t i = 0; i < scene_.vertices.size(); ++i)
    for (int k = 0; k < 3; ++k) v[3 * i + k] = scene_.vertices[i][k];
  for (size_t i = 0; i < scene_.triangles.size(); ++i)
    for (int k = 0; k < 3; ++k) t[3 * i + k] = static_cast<uint32_t>(scene_.triangles[i][k]);
  rtcCommitGeometry(geom);
  rtcAttachGeometry(impl_->scene, geom);
  rtcReleaseGeometry(geom);
  rtcCommitScene(impl_->scene);
  CheckDevice(impl_->device, "scene build");
  impl_->normals.resize(scene_.triangles.size());
  for (size_t i = 0; i < scene_.triangles.size(); ++i) {
    impl_->normals[i] = scene_.TriangleNormal(static_cast<int>(i));
  }
}

RayCaster::~RayCaster() = default;

float RayCaster::Cast(const Vec3f& o, const Vec3f& d, int32_t* triangle) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRayHit rh;
  rh.ray.org_x = o.x();
  rh.ray.org_y = o.y();
  rh.ray.org_z = o.z();
  rh.ray.dir_x = d.x();
  rh.ray.dir_y = d.y();
  rh.ray.dir_z = d.z();
  rh.ray.tnear = 0.0f;
  rh.ray.tfar = std::numeric_limits<float>::infinity();
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.flags = 0;
  rh.ray.time = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(impl_->scene, &ctx, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) {
    if (triangle) *triangle = -1;
    return std::numeric_limits<float>::infinity();
  }
  if (triangle) *triangle = static_cast<int32_t>(rh.hit.primID);
  return rh.ray.tfar;
}

bool RayCaster::Occluded(const Vec3f& a, const Vec3f& b, float eps) const {
  const Vec3f d = b - a;
  const float len = d.norm();
  if (len <= 2 * eps) return false;
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRay ray;
  ray.org_x = a.x();
  ray.org_y = a.y();
  ray.org_z = a.z();
  ray.dir_x = d.x() / len;
  ray.dir_y = d.y() / len;
  ray.dir_z = d.z() / len;
  ray.tnear = eps;
  ray.tfar = len - eps;
  ray.mask = 0xFFFFFFFFu;
  ray.flags = 0;
  ray.time = 0;
  rtcOccluded1(impl_->scene, &ctx, &ray);
  return ray.tfar < 0;  // Embree sets tfar = -inf on a hit
}

void RayCaster::OccludedFrom(const Vec3f& a, const Vec3f* b, int n, float eps,
                             uint8_t* occluded) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  alignas(64) RTCRay16 ray;  // Embree requires the packet and its mask aligned
  alignas(64) int valid[16];
  for (int i0 = 0; i0 < n; i0 += 16) {
    int active = 0;
    for (int k = 0; k < 16; ++k) {
      const int i = i0 + k;
      valid[k] = 0;
      if (i >= n) continue;
      // As Occluded(): a segment shorter than 2 eps is free.
      const Vec3f d = b[i] - a;
      const float len = d.norm();
      occluded[i] = 0;
      if (len <= 2 * eps) continue;
      valid[k] = -1;
      ++active;
      ray.org_x[k] = a.x();
      ray.org_y[k] = a.y();
      ray.org_z[k] = a.z();
      ray.dir_x[k] = d.x() / len;
      ray.dir_y[k] = d.y() / len;
      ray.dir_z[k] = d.z() / len;
      ray.tnear[k] = eps;
      ray.tfar[k] = len - eps;
      ray.mask[k] = 0xFFFFFFFFu;
      ray.flags[k] = 0;
      ray.time[k] = 0;
      ray.id[k] = static_cast<unsigned>(k);
    }
    if (active == 0) continue;
    rtcOccluded16(valid, impl_->scene, &ctx, &ray);
    for (int k = 0; k < 16; ++k)
      if (valid[k]) occluded[i0 + k] = ray.tfar[k] < 0 ? 1 : 0;  // tfar = -inf on a hit
  }
}

GBuffer RayCaster::Render(const PinholeCamera& cam, const SE3& world_from_cam, ThreadPool& pool,
                          bool with_albedo) const {
  GBuffer g;
  RenderInto(cam, world_from_cam, pool, with_albedo ? kAllParts : kAllParts & ~kAlbedo, &g);
  if (!with_albedo) g.albedo.Reset(cam.width, cam.height, Vec3f::Zero());
  return g;
}

void RayCaster::RenderInto(const PinholeCamera& cam, const SE3& world_from_cam, ThreadPool& pool,
                           unsigned parts, GBuffer* out) const {
  cam.Validate("render camera");
  RenderRowsInto(cam, std::vector<SE3>(static_cast<size_t>(cam.height), world_from_cam), pool,
                 parts, out);
}

void RayCaster::RenderRowsInto(const PinholeCamera& cam,
                               const std::vector<SE3>& world_from_cam_rows, ThreadPool& pool,
                               unsigned parts, GBuffer* out) const {
  cam.Validate("render camera");
  Require(world_from_cam_rows.size() == static_cast<size_t>(cam.height),
          "RenderRowsInto: ", world_from_cam_rows.size(), " row poses for ", cam.height, " rows");
  const int W = cam.width, H = cam.height;
  GBuffer& g = *out;
  const bool want_depth = parts & kDepth, want_triangle = parts & kTriangle,
             want_point = parts & kPoint, want_normal = parts & kNormal,
             want_albedo = parts & kAlbedo;
  // Sized here, filled below: every pixel of a wanted image is written (hit or miss).
  auto size = [W, H](auto& image, bool wanted, auto fill) {
    if (wanted && !image.SameSize(W, H)) image.Reset(W, H, fill);
  };
  size(g.depth, want_depth, 0.0f);
  size(g.triangle, want_triangle, int32_t{-1});
  size(g.point, want_point, Vec3f::Zero().eval());
  size(g.normal, want_normal, Vec3f::Zero().eval());
  size(g.albedo, want_albedo, Vec3f::Zero().eval());
  std::vector<Eigen::Matrix3f> row_R(static_cast<size_t>(H));
  std::vector<Vec3f> row_o(static_cast<size_t>(H));
  for (int y = 0; y < H; ++y) {
    row_R[y] = world_from_cam_rows[y].Rotation().cast<float>();
    row_o[y] = world_from_cam_rows[y].Translation().cast<float>();
  }
  // The camera-frame direction's x per column and y per row.
  std::vector<float> dir_x(static_cast<size_t>(W) + 3), dir_y(static_cast<size_t>(H) + 3);
  for (int x = 0; x < W + 3; ++x) dir_x[x] = static_cast<float>((x - cam.cx) / cam.fx);
  for (int y = 0; y < H + 3; ++y) dir_y[y] = static_cast<float>((y - cam.cy) / cam.fy);
  // Coherent 4x4 ray packets, one row of tiles per task.
  const int tiles_y = (H + 3) / 4;
  pool.ParallelFor(
      static_cast<size_t>(tiles_y),
      [&](size_t ty0, size_t ty1) {
        RTCIntersectContext ctx;
        rtcInitIntersectContext(&ctx);
        ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
        alignas(64) RTCRayHit16 rh;  // Embree requires the packet and its mask aligned
        alignas(64) int valid[16];
        NoiseCache noise;  // the texture lattice cells this task's pixels share
        for (int ty = static_cast<int>(ty0); ty < static_cast<int>(ty1); ++ty) {
          for (int tx = 0; tx < W; tx += 4) {
            Vec3f dirs[16];
            for (int k = 0; k < 16; ++k) {
              const int x = tx + (k & 3), y = 4 * ty + (k >> 2);
              valid[k] = (x < W && y < H) ? -1 : 0;
              // Direction with unit z in the camera frame: the hit distance t is the depth z.
              const Vec3f dc(dir_x[x], dir_y[y], 1.0f);
              const int ry = std::min(y, H - 1);  // rows past the image are not cast
              const Vec3f& o = row_o[ry];
              dirs[k] = row_R[ry] * dc;
              rh.ray.org_x[k] = o.x();
              rh.ray.org_y[k] = o.y();
              rh.ray.org_z[k] = o.z();
              rh.ray.dir_x[k] = dirs[k].x();
              rh.ray.dir_y[k] = dirs[k].y();
              rh.ray.dir_z[k] = dirs[k].z();
              rh.ray.tnear[k] = 0.0f;
              rh.ray.tfar[k] = std::numeric_limits<float>::infinity();
              rh.ray.mask[k] = 0xFFFFFFFFu;
              rh.ray.flags[k] = 0;
              rh.ray.time[k] = 0;
              rh.ray.id[k] = static_cast<unsigned>(k);
              rh.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
              rh.hit.instID[0][k] = RTC_INVALID_GEOMETRY_ID;
            }
            rtcIntersect16(valid, impl_->scene, &ctx, &rh);
            for (int k = 0; k < 16; ++k) {
              if (!valid[k]) continue;
              const int x = tx + (k & 3), y = 4 * ty + (k >> 2);
              if (rh.hit.geomID[k] == RTC_INVALID_GEOMETRY_ID) {
                if (want_depth) g.depth(x, y) = 0.0f;
                if (want_triangle) g.triangle(x, y) = -1;
                if (want_point) g.point(x, y) = Vec3f::Zero();
                if (want_normal) g.normal(x, y) = Vec3f::Zero();
                if (want_albedo) g.albedo(x, y) = Vec3f::Zero();
                continue;
              }
              const int32_t tri = static_cast<int32_t>(rh.hit.primID[k]);
              const float z = rh.ray.tfar[k];
              const Vec3f p = row_o[y] + z * dirs[k];
              if (want_depth) g.depth(x, y) = z;
              if (want_triangle) g.triangle(x, y) = tri;
              if (want_point) g.point(x, y) = p;
              if (want_normal) {
                Vec3f n = impl_->normals[static_cast<size_t>(tri)];
                if (n.dot(dirs[k]) > 0) n = -n;
                g.normal(x, y) = n;
              }
              if (want_albedo)
                g.albedo(x, y) = scene_.Albedo(tri, p, rh.hit.u[k], rh.hit.v[k], &noise);
            }
          }
        }
      },
      2);
}

}  // namespace nsl::synth
