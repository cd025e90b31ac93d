#pragma once
// 3D Gaussians of the map, stored as optimisable raw parameters (structure of arrays):
//   mean (world, m), log-scale (natural log of the three standard deviations, m),
//   rotation quaternion (w, x, y, z; need not be unit — normalised on use),
//   opacity logit (opacity = sigmoid(logit)), colour (linear RGB, unclamped; rendered as is).
// These map one-to-one onto the 3DGS PLY layout (io::GaussianCloud) apart from the colour, which
// PLY stores as SH degree-0 coefficients f_dc = (rgb - 0.5) / C0.

#include <Eigen/Core>
#include <vector>

#include "nslslam/core/gaussians.h"
#include "nslslam/core/se3.h"

namespace nsl::gsmap {

using Vec3f = Eigen::Vector3f;
using Vec4f = Eigen::Vector4f;

struct GaussianParams {
  std::vector<Vec3f> means;
  std::vector<Vec3f> log_scales;
  std::vector<Vec4f> rotations;  // (w, x, y, z)
  std::vector<float> opacity_logits;
  std::vector<Vec3f> colors;

  size_t size() const { return means.size(); }
  void Resize(size_t n);
  void Append(const Vec3f& mean, const Vec3f& log_scale, const Vec4f& rotation_wxyz,
              float opacity_logit, const Vec3f& color);
  // Throws nsl::Error if the arrays disagree in size or hold non-finite values.
  void Validate() const;
};

// Gradients with the same layout as GaussianParams.
struct GaussianGrads {
  std::vector<Vec3f> means, log_scales, colors;
  std::vector<Vec4f> rotations;
  std::vector<float> opacity_logits;
  void Reset(size_t n);
};

// Rotation matrix of a (not necessarily unit) quaternion (w, x, y, z).
Eigen::Matrix3f QuatToRotation(const Vec4f& q);
// World-frame covariance R diag(exp(2 log_scale)) R^T.
Eigen::Matrix3f Covariance(const Vec4f& q, const Vec3f& log_scale);

}  // namespace nsl::gsmap
