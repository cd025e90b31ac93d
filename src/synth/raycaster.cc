#include "nslslam/synth/raycaster.h"

#include <embree3/rtcore.h>

#include <cmath>
#include <limits>

#include "nslslam/core/error.h"

namespace nsl::synth {

struct RayCaster::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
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

GBuffer RayCaster::Render(const PinholeCamera& cam, const SE3& world_from_cam,
                          ThreadPool& pool) const {
  cam.Validate("render camera");
  const int W = cam.width, H = cam.height;
  GBuffer g;
  g.depth.Reset(W, H, 0.0f);
  g.triangle.Reset(W, H, -1);
  g.albedo.Reset(W, H, Vec3f::Zero());
  g.normal.Reset(W, H, Vec3f::Zero());
  g.point.Reset(W, H, Vec3f::Zero());
  const Eigen::Matrix3f R = world_from_cam.Rotation().cast<float>();
  const Vec3f o = world_from_cam.Translation().cast<float>();
  pool.ParallelFor(
      static_cast<size_t>(H),
      [&](size_t y0, size_t y1) {
        RTCIntersectContext ctx;
        rtcInitIntersectContext(&ctx);
        ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
        for (int y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
          for (int x = 0; x < W; ++x) {
            // Direction with unit z in the camera frame: the hit distance t is the depth z.
            const Vec3f dc(static_cast<float>((x - cam.cx) / cam.fx),
                           static_cast<float>((y - cam.cy) / cam.fy), 1.0f);
            const Vec3f d = R * dc;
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
            if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) continue;
            const int32_t tri = static_cast<int32_t>(rh.hit.primID);
            const float z = rh.ray.tfar;
            const Vec3f p = o + z * d;
            Vec3f n = scene_.TriangleNormal(tri);
            if (n.dot(d) > 0) n = -n;
            g.depth(x, y) = z;
            g.triangle(x, y) = tri;
            g.point(x, y) = p;
            g.normal(x, y) = n;
            g.albedo(x, y) = scene_.Albedo(tri, p, rh.hit.u, rh.hit.v);
          }
        }
      },
      4);
  return g;
}

}  // namespace nsl::synth
