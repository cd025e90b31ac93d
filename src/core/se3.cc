#include "nslslam/core/se3.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

#include "nslslam/core/error.h"

namespace nsl {
namespace so3 {

Mat3 Hat(const Vec3& v) {
  Mat3 m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

Vec3 Vee(const Mat3& m) { return Vec3(m(2, 1), m(0, 2), m(1, 0)); }

Mat3 Exp(const Vec3& omega) {
  const double theta2 = omega.squaredNorm();
  const Mat3 K = Hat(omega);
  double a, b;  // R = I + a K + b K^2
  if (theta2 < 1e-10) {
    a = 1.0 - theta2 / 6.0;
    b = 0.5 - theta2 / 24.0;
  } else {
    const double theta = std::sqrt(theta2);
    a = std::sin(theta) / theta;
    b = (1.0 - std::cos(theta)) / theta2;
  }
  return Mat3::Identity() + a * K + b * K * K;
}

Vec3 Log(const Mat3& R) {
  const double cos_theta = std::clamp(0.5 * (R.trace() - 1.0), -1.0, 1.0);
  const double theta = std::acos(cos_theta);
  const Vec3 w = Vee(R - R.transpose());  // = 2 sin(theta) * axis
  if (theta < 1e-5) {
    // sin(theta)/theta ~ 1 - theta^2/6
    return 0.5 * (1.0 + theta * theta / 6.0) * w;
  }
  if (M_PI - theta > 1e-4) {
    return theta / (2.0 * std::sin(theta)) * w;
  }
  // Near pi: the symmetric part is (R + R^T)/2 = cos I + (1 - cos) a a^T, which gives a a^T
  // exactly.
  const Mat3 aat = (0.5 * (R + R.transpose()) - cos_theta * Mat3::Identity()) / (1.0 - cos_theta);
  int k = 0;
  aat.diagonal().maxCoeff(&k);
  Vec3 axis = aat.col(k) / std::sqrt(std::max(aat(k, k), 1e-300));
  axis.normalize();
  if (axis.dot(w) < 0) axis = -axis;
  return theta * axis;
}

Mat3 LeftJacobian(const Vec3& omega) {
  const double theta2 = omega.squaredNorm();
  const Mat3 K = Hat(omega);
  if (theta2 < 1e-10) return Mat3::Identity() + 0.5 * K + K * K / 6.0;
  const double theta = std::sqrt(theta2);
  const double a = (1.0 - std::cos(theta)) / theta2;
  const double b = (theta - std::sin(theta)) / (theta2 * theta);
  return Mat3::Identity() + a * K + b * K * K;
}

Mat3 LeftJacobianInverse(const Vec3& omega) {
  const double theta2 = omega.squaredNorm();
  const Mat3 K = Hat(omega);
  if (theta2 < 1e-10) return Mat3::Identity() - 0.5 * K + K * K / 12.0;
  const double theta = std::sqrt(theta2);
  const double half = 0.5 * theta;
  const double c = (1.0 - half * std::cos(half) / std::sin(half)) / theta2;
  return Mat3::Identity() - 0.5 * K + c * K * K;
}

Mat3 RightJacobian(const Vec3& omega) { return LeftJacobian(-omega); }
Mat3 RightJacobianInverse(const Vec3& omega) { return LeftJacobianInverse(-omega); }

Mat3 Orthonormalize(const Mat3& m) {
  Eigen::JacobiSVD<Mat3> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 U = svd.matrixU();
  const Mat3 V = svd.matrixV();
  if ((U * V.transpose()).determinant() < 0) U.col(2) *= -1.0;
  return U * V.transpose();
}

}  // namespace so3

namespace {
Quat Canonical(Quat q) {
  q.normalize();
  if (q.w() < 0) q.coeffs() *= -1.0;
  return q;
}
}  // namespace

SE3::SE3(const Quat& q, const Vec3& t) : q_(Canonical(q)), t_(t) {}
SE3::SE3(const Mat3& R, const Vec3& t) : q_(Canonical(Quat(R))), t_(t) {}

SE3 SE3::FromMatrix(const Mat4& m) {
  Require(m.allFinite(), "transform has non-finite entries");
  Require((m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() < 1e-6,
          "transform's last row is not [0 0 0 1]");
  const Mat3 R = m.topLeftCorner<3, 3>();
  Require(
      (R * R.transpose() - Mat3::Identity()).cwiseAbs().maxCoeff() < 1e-5 && R.determinant() > 0,
      "transform's rotation block is not a rotation matrix");
  return SE3(so3::Orthonormalize(R), m.topRightCorner<3, 1>());
}

SE3 SE3::Exp(const Vec6& xi) {
  const Vec3 omega = xi.head<3>();
  const Vec3 upsilon = xi.tail<3>();
  return SE3(so3::Exp(omega), so3::LeftJacobian(omega) * upsilon);
}

Vec6 SE3::Log() const {
  const Vec3 omega = so3::Log(Rotation());
  Vec6 xi;
  xi.head<3>() = omega;
  xi.tail<3>() = so3::LeftJacobianInverse(omega) * t_;
  return xi;
}

SE3 SE3::Inverse() const {
  const Quat qi = q_.conjugate();
  return SE3(qi, -(qi * t_));
}

Mat4 SE3::Matrix() const {
  Mat4 m = Mat4::Identity();
  m.topLeftCorner<3, 3>() = Rotation();
  m.topRightCorner<3, 1>() = t_;
  return m;
}

Mat6 SE3::Adjoint() const {
  const Mat3 R = Rotation();
  Mat6 ad = Mat6::Zero();
  ad.topLeftCorner<3, 3>() = R;
  ad.bottomRightCorner<3, 3>() = R;
  ad.bottomLeftCorner<3, 3>() = so3::Hat(t_) * R;
  return ad;
}

SE3 SE3::operator*(const SE3& other) const { return SE3(q_ * other.q_, q_ * other.t_ + t_); }

Mat36 SE3::ActionJacobian(const Vec3& p) const {
  Mat36 J;
  J.leftCols<3>() = -so3::Hat(*this * p);
  J.rightCols<3>() = Mat3::Identity();
  return J;
}

double SE3::AngleRad() const { return so3::Log(Rotation()).norm(); }

SE3 Interpolate(const SE3& a, const SE3& b, double s) {
  return SE3(a.Quaternion().slerp(s, b.Quaternion()),
             (1.0 - s) * a.Translation() + s * b.Translation());
}

SE3 InterpolateWithVelocities(const SE3& a, const Vec3& va, const SE3& b, const Vec3& vb,
                              double duration, double s) {
  Require(duration > 0 && std::isfinite(duration), "InterpolateWithVelocities: duration ", duration,
          " is not positive");
  const double s2 = s * s, s3 = s2 * s;
  const Vec3 p = (2 * s3 - 3 * s2 + 1) * a.Translation() + (s3 - 2 * s2 + s) * duration * va +
                 (-2 * s3 + 3 * s2) * b.Translation() + (s3 - s2) * duration * vb;
  return SE3(a.Quaternion().slerp(s, b.Quaternion()), p);
}

SE3 Geodesic(const SE3& a, const SE3& b, double s) {
  return a * SE3::Exp(s * (a.Inverse() * b).Log());
}

}  // namespace nsl
