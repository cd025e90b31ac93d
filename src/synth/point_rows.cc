#include "nslslam/synth/point_rows.h"

namespace nsl::synth {

void TransformPoints(const SE3& T, size_t n, const double* __restrict x, const double* __restrict y,
                     const double* __restrict z, double* __restrict ox, double* __restrict oy,
                     double* __restrict oz) {
  const Quat& q = T.Quaternion();
  const double qw = q.w(), qx = q.x(), qy = q.y(), qz = q.z();
  const double tx = T.Translation().x(), ty = T.Translation().y(), tz = T.Translation().z();
  for (size_t i = 0; i < n; ++i) {
    const double vx = x[i], vy = y[i], vz = z[i];
    // uv = q.vec x v, doubled (Eigen's cross: l1 r2 - l2 r1, l2 r0 - l0 r2, l0 r1 - l1 r0).
    double ux = qy * vz - qz * vy, uy = qz * vx - qx * vz, uz = qx * vy - qy * vx;
    ux += ux;
    uy += uy;
    uz += uz;
    // v + w uv + q.vec x uv, then + t.
    const double cx = qy * uz - qz * uy, cy = qz * ux - qx * uz, cz = qx * uy - qy * ux;
    ox[i] = ((vx + qw * ux) + cx) + tx;
    oy[i] = ((vy + qw * uy) + cy) + ty;
    oz[i] = ((vz + qw * uz) + cz) + tz;
  }
}

void ProjectPoints(const PinholeCamera& c, size_t n, const double* __restrict x,
                   const double* __restrict y, const double* __restrict z, double* __restrict u,
                   double* __restrict v) {
  const double fx = c.fx, fy = c.fy, cx = c.cx, cy = c.cy;
  for (size_t i = 0; i < n; ++i) {
    u[i] = fx * x[i] / z[i] + cx;
    v[i] = fy * y[i] / z[i] + cy;
  }
}

}  // namespace nsl::synth
