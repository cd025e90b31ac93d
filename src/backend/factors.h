#pragma once
// The backend's factors as Ceres cost functions, with analytic Jacobians (tests check each one
// against central differences along the manifold).
//
// POSE BLOCKS. A pose is 7 doubles [qx qy qz qw tx ty tz] holding world_from_cam (Eigen's
// quaternion memory order). Its manifold is SE(3) with the project's tangent [omega; upsilon]
// and left updates, Plus(T, d) = Exp(d) * T. The cost functions give their Jacobian with respect
// to the tangent in the first 6 columns of the 7 (the 7th is zero) and the manifold's
// PlusJacobian is [I6; 0]: Ceres only ever uses their product, which is then the tangent
// Jacobian itself.

#include <ceres/ceres.h>

#include "nslslam/core/camera.h"
#include "nslslam/core/se3.h"

namespace nsl::backend {

constexpr int kPoseSize = 7;

void PoseToParams(const SE3& world_from_cam, double* params);
SE3 PoseFromParams(const double* params);

// The 6x6 left Jacobian of SE(3) and its inverse, [omega; upsilon] ordering:
// Exp(xi + d) ~= Exp(J_l(xi) d) Exp(xi).
Mat6 Se3LeftJacobian(const Vec6& xi);
Mat6 Se3LeftJacobianInverse(const Vec6& xi);

class Se3Manifold final : public ceres::Manifold {
 public:
  int AmbientSize() const override { return kPoseSize; }
  int TangentSize() const override { return 6; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override;
  bool PlusJacobian(const double* x, double* jacobian) const override;
  bool Minus(const double* y, const double* x, double* y_minus_x) const override;
  bool MinusJacobian(const double* x, double* jacobian) const override;
};

// A landmark L (world) seen at `pixel` by the camera at pose T: (pi(A T^-1 L) - pixel) / sigma,
// where A = rgb_from_cam places the camera that took the pixel relative to the pose's (the colour
// exposure relative to the depth instant; identity when they coincide). Behind the camera the
// residual is a large constant with zero Jacobians.
class ReprojectionCost final : public ceres::SizedCostFunction<2, kPoseSize, 3> {
 public:
  ReprojectionCost(const PinholeCamera& camera, const Vec2& pixel, double sigma_px,
                   const SE3& rgb_from_cam = SE3());
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  PinholeCamera camera_;
  Vec2 pixel_;
  double inv_sigma_;
  Mat3 rgb_from_cam_r_;
  Vec3 rgb_from_cam_t_;
};

// The depth's range to a landmark: (|T^-1 L| - range) / sigma.
class RangeCost final : public ceres::SizedCostFunction<1, kPoseSize, 3> {
 public:
  RangeCost(double range, double sigma_m);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  double range_, inv_sigma_;
};

// Relative pose between two keyframes, measured i_from_j: sqrt_info * Log(Z^-1 T_i^-1 T_j).
class RelativePoseCost final : public ceres::SizedCostFunction<6, kPoseSize, kPoseSize> {
 public:
  RelativePoseCost(const SE3& i_from_j, const Mat6& sqrt_information);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  SE3 j_from_i_measured_;  // Z^-1
  Mat6 sqrt_information_;
};

}  // namespace nsl::backend
