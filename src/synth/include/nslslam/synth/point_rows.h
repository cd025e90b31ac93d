#pragma once
// Point-by-point camera geometry over arrays (a row of pixels at a time), laid out so that the
// compiler runs it two doubles at a time. Every value is bit-for-bit what the point-by-point
// form gives (the same IEEE operations in the same order, element by element).

#include <cstddef>

#include "nslslam/core/camera.h"
#include "nslslam/core/se3.h"

namespace nsl::synth {

// (ox, oy, oz)[i] = T * (x, y, z)[i] for i < n, with SE3::operator*'s arithmetic: Eigen's
// quaternion-vector product (uv = 2 q.vec x p; p + w uv + q.vec x uv), then + t.
void TransformPoints(const SE3& T, size_t n, const double* x, const double* y, const double* z,
                     double* ox, double* oy, double* oz);

// (u, v)[i] = camera.Project((x, y, z)[i]) for i < n: fx x / z + cx, fy y / z + cy.
void ProjectPoints(const PinholeCamera& camera, size_t n, const double* x, const double* y,
                   const double* z, double* u, double* v);

}  // namespace nsl::synth
