#pragma once
// Rigid-body geometry: SO(3) and SE(3) with exp/log and their Jacobians.
//
// CONVENTIONS (fixed here, once, for the whole project)
// - Frames: a transform is named by the frames it maps between, target_from_source:
//   p_world = world_from_cam * p_cam. Composition chains names: a_from_c = a_from_b * b_from_c.
// - Camera frame as OpenCV: x right, y down, z forward.
// - Tangent vectors are 6-vectors xi = [omega; upsilon]: rotation FIRST, translation second.
//   Exp(xi) = [[Exp_SO3(omega), J_l(omega) * upsilon], [0, 1]].
// - Updates are left-multiplied: T <- Exp(delta) * T (perturbation in the target/world frame).
// - Quaternions: Eigen's Quaterniond, which stores (x, y, z, w) in memory but is constructed as
//   Quaterniond(w, x, y, z). TUM files are "tx ty tz qx qy qz qw" on disk; only the io module
//   converts between the two. Quaternions are kept unit-norm with w >= 0 after normalisation.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

namespace nsl {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Vec4 = Eigen::Vector4d;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat3 = Eigen::Matrix3d;
using Mat4 = Eigen::Matrix4d;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Mat36 = Eigen::Matrix<double, 3, 6>;
using Quat = Eigen::Quaterniond;

namespace so3 {
// [v]x, the skew-symmetric cross-product matrix.
Mat3 Hat(const Vec3& v);
Vec3 Vee(const Mat3& m);
// Rodrigues' formula; exact near zero by Taylor expansion.
Mat3 Exp(const Vec3& omega);
// Rotation vector with angle in [0, pi]; robust near 0 and near pi.
Vec3 Log(const Mat3& R);
// Left Jacobian J_l(omega): Exp(omega + d) ~= Exp(J_l d) Exp(omega). J_r(omega) = J_l(-omega).
Mat3 LeftJacobian(const Vec3& omega);
Mat3 LeftJacobianInverse(const Vec3& omega);
Mat3 RightJacobian(const Vec3& omega);
Mat3 RightJacobianInverse(const Vec3& omega);
// Nearest rotation matrix (SVD projection), for re-orthonormalising accumulated products.
Mat3 Orthonormalize(const Mat3& m);
}  // namespace so3

class SE3 {
 public:
  SE3() : q_(Quat::Identity()), t_(Vec3::Zero()) {}
  SE3(const Quat& q, const Vec3& t);
  SE3(const Mat3& R, const Vec3& t);

  static SE3 Identity() { return SE3(); }
  // Throws nsl::Error if the upper-left block is not a rotation (tolerance 1e-6) or the last row
  // is not [0 0 0 1].
  static SE3 FromMatrix(const Mat4& m);
  static SE3 Exp(const Vec6& xi);
  static SE3 Trans(double x, double y, double z) { return SE3(Quat::Identity(), Vec3(x, y, z)); }
  static SE3 Rot(const Vec3& omega) { return SE3(so3::Exp(omega), Vec3::Zero()); }

  Vec6 Log() const;
  SE3 Inverse() const;
  Mat4 Matrix() const;
  Mat3 Rotation() const { return q_.toRotationMatrix(); }
  const Quat& Quaternion() const { return q_; }
  const Vec3& Translation() const { return t_; }
  // 6x6 adjoint for [omega; upsilon] ordering: Exp(Ad_T xi) = T Exp(xi) T^-1.
  Mat6 Adjoint() const;

  SE3 operator*(const SE3& other) const;
  Vec3 operator*(const Vec3& p) const { return q_ * p + t_; }

  // d(Exp(delta) * T * p)/d(delta) at delta = 0, i.e. [-[T p]x, I].
  Mat36 ActionJacobian(const Vec3& p) const;

  // Rotation angle in radians and translation norm of this transform.
  double AngleRad() const;
  double TranslationNorm() const { return t_.norm(); }
  double AngleDeg() const { return AngleRad() * (180.0 / M_PI); }
  // Whether this motion is within max_m of translation and max_deg of rotation (both inclusive).
  bool Within(double max_m, double max_deg) const {
    return TranslationNorm() <= max_m && AngleDeg() <= max_deg;
  }
  bool AllFinite() const { return q_.coeffs().allFinite() && t_.allFinite(); }

 private:
  Quat q_;
  Vec3 t_;
};

// Interpolates between two poses with s in [0, 1]: slerp on rotation, linear on translation
// (what trajectory timestamp interpolation uses). Geodesic(a, b, s) = a * Exp(s * Log(a^-1 b))
// interpolates on the SE(3) manifold instead (screw motion).
SE3 Interpolate(const SE3& a, const SE3& b, double s);
SE3 Geodesic(const SE3& a, const SE3& b, double s);
// Between pose a at time 0 and pose b at time `duration` (> 0), with the camera's velocities
// va and vb (m/s, world frame) there: slerp on rotation as Interpolate, and on translation the
// cubic (Hermite) curve through both positions with both velocities, at time s * duration. With
// both velocities the chord (b - a) / duration it is Interpolate.
SE3 InterpolateWithVelocities(const SE3& a, const Vec3& va, const SE3& b, const Vec3& vb,
                              double duration, double s);

}  // namespace nsl
