#include "nslslam/gsmap/gaussians.h"

#include <cmath>

#include "nslslam/core/error.h"

namespace nsl::gsmap {

void GaussianParams::Resize(size_t n) {
  means.resize(n, Vec3f::Zero());
  log_scales.resize(n, Vec3f::Constant(-4.0f));
  rotations.resize(n, Vec4f(1, 0, 0, 0));
  opacity_logits.resize(n, 0.0f);
  colors.resize(n, Vec3f::Constant(0.5f));
}

void GaussianParams::Append(const Vec3f& mean, const Vec3f& log_scale, const Vec4f& rotation,
                            float opacity_logit, const Vec3f& color) {
  means.push_back(mean);
  log_scales.push_back(log_scale);
  rotations.push_back(rotation);
  opacity_logits.push_back(opacity_logit);
  colors.push_back(color);
}

void GaussianParams::Validate() const {
  const size_t n = means.size();
  Require(log_scales.size() == n && rotations.size() == n && opacity_logits.size() == n &&
              colors.size() == n,
          "Gaussian parameters: arrays of different sizes");
  for (size_t i = 0; i < n; ++i) {
    Require(means[i].allFinite() && log_scales[i].allFinite() && rotations[i].allFinite() &&
                std::isfinite(opacity_logits[i]) && colors[i].allFinite(),
            "Gaussian ", i, " has a non-finite parameter");
    Require(rotations[i].squaredNorm() > 1e-12f, "Gaussian ", i, " has a zero quaternion");
  }
}

void GaussianGrads::Reset(size_t n) {
  means.assign(n, Vec3f::Zero());
  log_scales.assign(n, Vec3f::Zero());
  colors.assign(n, Vec3f::Zero());
  rotations.assign(n, Vec4f::Zero());
  opacity_logits.assign(n, 0.0f);
}

Eigen::Matrix3f QuatToRotation(const Vec4f& q_raw) {
  const Vec4f q = q_raw / q_raw.norm();
  const float w = q[0], x = q[1], y = q[2], z = q[3];
  Eigen::Matrix3f R;
  R << 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),  //
      2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),   //
      2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y);
  return R;
}

Eigen::Matrix3f Covariance(const Vec4f& q, const Vec3f& log_scale) {
  const Eigen::Matrix3f R = QuatToRotation(q);
  const Vec3f s2 = (2.0f * log_scale).array().exp();
  return R * s2.asDiagonal() * R.transpose();
}

}  // namespace nsl::gsmap
