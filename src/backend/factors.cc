#include "factors.h"

#include <cmath>

namespace nsl::backend {
namespace {

using RowMat27 = Eigen::Matrix<double, 2, 7, Eigen::RowMajor>;
using RowMat23 = Eigen::Matrix<double, 2, 3, Eigen::RowMajor>;
using RowMat17 = Eigen::Matrix<double, 1, 7, Eigen::RowMajor>;
using RowMat67 = Eigen::Matrix<double, 6, 7, Eigen::RowMajor>;
using RowMat76 = Eigen::Matrix<double, 7, 6, Eigen::RowMajor>;

// Q of the SE(3) left Jacobian (Barfoot, State Estimation for Robotics, eq. 7.86), with the
// rotation part omega and the translation part upsilon.
Mat3 LeftJacobianQ(const Vec3& omega, const Vec3& upsilon) {
  const double t = omega.norm();
  const Mat3 W = so3::Hat(omega), U = so3::Hat(upsilon);
  double c1, c2, c3;
  if (t < 0.05) {
    // Series: the closed forms cancel catastrophically near zero.
    const double t2 = t * t;
    c1 = 1.0 / 6.0 - t2 / 120.0;
    c2 = 1.0 / 24.0 - t2 / 720.0;
    c3 = 1.0 / 120.0 - t2 / 2520.0;
  } else {
    const double s = std::sin(t), c = std::cos(t);
    c1 = (t - s) / (t * t * t);
    c2 = (t * t + 2 * c - 2) / (2 * t * t * t * t);
    c3 = (2 * t - 3 * s + t * c) / (2 * t * t * t * t * t);
  }
  return 0.5 * U + c1 * (W * U + U * W + W * U * W) + c2 * (W * W * U + U * W * W - 3 * W * U * W) +
         c3 * (W * U * W * W + W * W * U * W);
}

}  // namespace

void PoseToParams(const SE3& world_from_cam, double* params) {
  const Quat& q = world_from_cam.Quaternion();
  params[0] = q.x();
  params[1] = q.y();
  params[2] = q.z();
  params[3] = q.w();
  const Vec3& t = world_from_cam.Translation();
  params[4] = t.x();
  params[5] = t.y();
  params[6] = t.z();
}

SE3 PoseFromParams(const double* params) {
  return SE3(Quat(params[3], params[0], params[1], params[2]),
             Vec3(params[4], params[5], params[6]));
}

Mat6 Se3LeftJacobian(const Vec6& xi) {
  const Vec3 omega = xi.head<3>(), upsilon = xi.tail<3>();
  const Mat3 J = so3::LeftJacobian(omega);
  Mat6 out = Mat6::Zero();
  out.topLeftCorner<3, 3>() = J;
  out.bottomRightCorner<3, 3>() = J;
  out.bottomLeftCorner<3, 3>() = LeftJacobianQ(omega, upsilon);
  return out;
}

Mat6 Se3LeftJacobianInverse(const Vec6& xi) {
  const Vec3 omega = xi.head<3>(), upsilon = xi.tail<3>();
  const Mat3 Ji = so3::LeftJacobianInverse(omega);
  Mat6 out = Mat6::Zero();
  out.topLeftCorner<3, 3>() = Ji;
  out.bottomRightCorner<3, 3>() = Ji;
  out.bottomLeftCorner<3, 3>() = -Ji * LeftJacobianQ(omega, upsilon) * Ji;
  return out;
}

bool Se3Manifold::Plus(const double* x, const double* delta, double* x_plus_delta) const {
  const Eigen::Map<const Vec6> d(delta);
  PoseToParams(SE3::Exp(d) * PoseFromParams(x), x_plus_delta);
  return true;
}

bool Se3Manifold::PlusJacobian(const double*, double* jacobian) const {
  Eigen::Map<RowMat76> J(jacobian);
  J.setZero();
  J.topRows<6>().setIdentity();
  return true;
}

bool Se3Manifold::Minus(const double* y, const double* x, double* y_minus_x) const {
  Eigen::Map<Vec6> out(y_minus_x);
  out = (PoseFromParams(y) * PoseFromParams(x).Inverse()).Log();
  return true;
}

bool Se3Manifold::MinusJacobian(const double*, double* jacobian) const {
  Eigen::Map<RowMat67> J(jacobian);
  J.setZero();
  J.leftCols<6>().setIdentity();
  return true;
}

ReprojectionCost::ReprojectionCost(const PinholeCamera& camera, const Vec2& pixel, double sigma_px,
                                   const SE3& rgb_from_cam)
    : camera_(camera),
      pixel_(pixel),
      inv_sigma_(1.0 / sigma_px),
      rgb_from_cam_r_(rgb_from_cam.Rotation()),
      rgb_from_cam_t_(rgb_from_cam.Translation()) {}

bool ReprojectionCost::Evaluate(double const* const* parameters, double* residuals,
                                double** jacobians) const {
  const SE3 T = PoseFromParams(parameters[0]);
  const Eigen::Map<const Vec3> L(parameters[1]);
  // The landmark in the pose's camera, then in the camera that took the pixel.
  const Mat3 Rt = rgb_from_cam_r_ * T.Rotation().transpose();
  const Vec3 p = Rt * (L - T.Translation()) + rgb_from_cam_t_;
  if (!(p.z() > 1e-6)) {
    // Behind the camera: no gradient points back to a valid projection; let the robust loss
    // see a large, constant residual.
    residuals[0] = residuals[1] = 1e3;
    if (jacobians) {
      if (jacobians[0]) Eigen::Map<RowMat27>{jacobians[0]}.setZero();
      if (jacobians[1]) Eigen::Map<RowMat23>{jacobians[1]}.setZero();
    }
    return true;
  }
  const double iz = 1.0 / p.z();
  Eigen::Map<Vec2> res(residuals);
  res = inv_sigma_ * (camera_.Project(p) - pixel_);
  if (!jacobians) return true;
  RowMat23 Jp;
  Jp << camera_.fx * iz, 0, -camera_.fx * p.x() * iz * iz, 0, camera_.fy * iz,
      -camera_.fy * p.y() * iz * iz;
  const RowMat23 JpRt = inv_sigma_ * Jp * Rt;
  if (jacobians[0]) {
    Eigen::Map<RowMat27> J(jacobians[0]);
    J.leftCols<3>() = JpRt * so3::Hat(L);  // p' = A R^T (L - t - upsilon - omega x L) + a
    J.middleCols<3>(3) = -JpRt;
    J.col(6).setZero();
  }
  if (jacobians[1]) Eigen::Map<RowMat23>{jacobians[1]} = JpRt;
  return true;
}

RangeCost::RangeCost(double range, double sigma_m) : range_(range), inv_sigma_(1.0 / sigma_m) {}

bool RangeCost::Evaluate(double const* const* parameters, double* residuals,
                         double** jacobians) const {
  const SE3 T = PoseFromParams(parameters[0]);
  const Eigen::Map<const Vec3> L(parameters[1]);
  const Vec3 d = L - T.Translation();  // |T^-1 L| = |L - t|
  const double n = d.norm();
  residuals[0] = inv_sigma_ * (n - range_);
  if (!jacobians) return true;
  const Eigen::RowVector3d u =
      n > 1e-12 ? Eigen::RowVector3d(d.transpose() / n) : Eigen::RowVector3d::Zero();
  if (jacobians[0]) {
    Eigen::Map<RowMat17> J(jacobians[0]);
    // t' = t + omega x t + upsilon: d' = d + [t]x omega - upsilon.
    J.leftCols<3>() = inv_sigma_ * u * so3::Hat(T.Translation());
    J.middleCols<3>(3) = -inv_sigma_ * u;
    J(0, 6) = 0;
  }
  if (jacobians[1]) Eigen::Map<Eigen::RowVector3d>{jacobians[1]} = inv_sigma_ * u;
  return true;
}

RelativePoseCost::RelativePoseCost(const SE3& i_from_j, const Mat6& sqrt_information)
    : j_from_i_measured_(i_from_j.Inverse()), sqrt_information_(sqrt_information) {}

bool RelativePoseCost::Evaluate(double const* const* parameters, double* residuals,
                                double** jacobians) const {
  const SE3 Ti = PoseFromParams(parameters[0]), Tj = PoseFromParams(parameters[1]);
  const SE3 A = j_from_i_measured_ * Ti.Inverse();  // Z^-1 T_i^-1
  const Vec6 xi = (A * Tj).Log();
  Eigen::Map<Vec6> res(residuals);
  res = sqrt_information_ * xi;
  if (!jacobians) return true;
  // E = A T_j; T_j <- Exp(d) T_j gives E <- Exp(Ad_A d) E, T_i <- Exp(d) T_i gives
  // E <- Exp(-Ad_A d) E; Log(Exp(a) E) ~= Log(E) + J_l^-1(Log E) a.
  const Mat6 D = sqrt_information_ * Se3LeftJacobianInverse(xi) * A.Adjoint();
  if (jacobians[0]) {
    Eigen::Map<RowMat67> J(jacobians[0]);
    J.leftCols<6>() = -D;
    J.col(6).setZero();
  }
  if (jacobians[1]) {
    Eigen::Map<RowMat67> J(jacobians[1]);
    J.leftCols<6>() = D;
    J.col(6).setZero();
  }
  return true;
}

}  // namespace nsl::backend
