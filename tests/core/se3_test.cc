#include "nslslam/core/se3.h"

#include <gtest/gtest.h>

#include <random>

#include "nslslam/core/error.h"

namespace nsl {
namespace {

Vec6 RandomXi(std::mt19937& rng, double rot_scale, double trans_scale) {
  std::normal_distribution<double> n(0.0, 1.0);
  Vec6 xi;
  for (int i = 0; i < 3; ++i) xi[i] = rot_scale * n(rng);
  for (int i = 3; i < 6; ++i) xi[i] = trans_scale * n(rng);
  return xi;
}

TEST(SO3, ExpLogRoundTripIncludingSmallAndNearPi) {
  std::mt19937 rng(1);
  for (double scale : {1e-9, 1e-6, 1e-3, 0.5, 1.5}) {
    for (int k = 0; k < 50; ++k) {
      const Vec6 xi = RandomXi(rng, scale, 0);
      Vec3 w = xi.head<3>();
      if (w.norm() > 3.0) w *= 3.0 / w.norm();
      EXPECT_LT((so3::Log(so3::Exp(w)) - w).norm(), 1e-9 + 1e-9 * w.norm()) << w.transpose();
    }
  }
  // Angles close to pi, where the naive formula breaks down.
  for (double eps : {1e-3, 1e-5, 1e-7, 0.0}) {
    const Vec3 axis = Vec3(1, -2, 0.5).normalized();
    const Vec3 w = (M_PI - eps) * axis;
    const Mat3 R = so3::Exp(w);
    EXPECT_LT((so3::Exp(so3::Log(R)) - R).norm(), 1e-6) << eps;
    if (eps > 0) {
      EXPECT_LT((so3::Log(R) - w).norm(), 1e-5) << eps;
    }
  }
}

TEST(SO3, ExpIsARotation) {
  std::mt19937 rng(2);
  for (int k = 0; k < 20; ++k) {
    const Mat3 R = so3::Exp(RandomXi(rng, 1.0, 0).head<3>());
    EXPECT_LT((R * R.transpose() - Mat3::Identity()).norm(), 1e-12);
    EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
  }
}

TEST(SO3, LeftJacobianMatchesFiniteDifferences) {
  // Exp(w + d) ~= Exp(J_l(w) d) Exp(w)  =>  J_l(w) = d Log(Exp(w + d) Exp(w)^T) / d d.
  std::mt19937 rng(3);
  const double h = 1e-6;
  for (int k = 0; k < 10; ++k) {
    const Vec3 w = RandomXi(rng, 0.8, 0).head<3>();
    Mat3 J_fd;
    for (int i = 0; i < 3; ++i) {
      Vec3 d = Vec3::Zero();
      d[i] = h;
      const Vec3 plus = so3::Log(so3::Exp(w + d) * so3::Exp(w).transpose());
      const Vec3 minus = so3::Log(so3::Exp(w - d) * so3::Exp(w).transpose());
      J_fd.col(i) = (plus - minus) / (2 * h);
    }
    EXPECT_LT((so3::LeftJacobian(w) - J_fd).norm(), 1e-7);
    EXPECT_LT((so3::LeftJacobianInverse(w) * so3::LeftJacobian(w) - Mat3::Identity()).norm(),
              1e-10);
    EXPECT_LT((so3::RightJacobianInverse(w) * so3::RightJacobian(w) - Mat3::Identity()).norm(),
              1e-10);
  }
}

TEST(SE3, ExpLogRoundTrip) {
  std::mt19937 rng(4);
  for (int k = 0; k < 100; ++k) {
    const Vec6 xi = RandomXi(rng, 0.7, 2.0);
    EXPECT_LT((SE3::Exp(xi).Log() - xi).norm(), 1e-9);
    const SE3 T = SE3::Exp(xi);
    const SE3 T2 = SE3::Exp(T.Log());
    EXPECT_LT((T.Matrix() - T2.Matrix()).norm(), 1e-10);
  }
}

TEST(SE3, CompositionInverseAndMatrixAgree) {
  std::mt19937 rng(5);
  const SE3 a = SE3::Exp(RandomXi(rng, 0.5, 1.0));
  const SE3 b = SE3::Exp(RandomXi(rng, 0.5, 1.0));
  EXPECT_LT(((a * b).Matrix() - a.Matrix() * b.Matrix()).norm(), 1e-12);
  EXPECT_LT(((a * a.Inverse()).Matrix() - Mat4::Identity()).norm(), 1e-12);
  const Vec3 p(0.3, -1.0, 2.0);
  EXPECT_LT((a * p - (a.Matrix() * p.homogeneous()).head<3>()).norm(), 1e-12);
  EXPECT_LT((SE3::FromMatrix(a.Matrix()).Matrix() - a.Matrix()).norm(), 1e-12);
}

TEST(SE3, ActionJacobianMatchesFiniteDifferences) {
  std::mt19937 rng(6);
  const SE3 T = SE3::Exp(RandomXi(rng, 0.6, 1.0));
  const Vec3 p(0.4, 0.1, 1.7);
  const double h = 1e-6;
  Mat36 J_fd;
  for (int i = 0; i < 6; ++i) {
    Vec6 d = Vec6::Zero();
    d[i] = h;
    J_fd.col(i) = ((SE3::Exp(d) * T) * p - (SE3::Exp(-d) * T) * p) / (2 * h);
  }
  EXPECT_LT((T.ActionJacobian(p) - J_fd).norm(), 1e-8);
}

TEST(SE3, AdjointConjugatesTangentVectors) {
  std::mt19937 rng(7);
  const SE3 T = SE3::Exp(RandomXi(rng, 0.6, 1.0));
  const Vec6 xi = RandomXi(rng, 0.3, 0.5);
  const SE3 lhs = T * SE3::Exp(xi) * T.Inverse();
  const SE3 rhs = SE3::Exp(T.Adjoint() * xi);
  EXPECT_LT((lhs.Matrix() - rhs.Matrix()).norm(), 1e-10);
}

TEST(SE3, TangentOrderIsRotationThenTranslation) {
  Vec6 xi = Vec6::Zero();
  xi[3] = 1.0;  // translation x
  EXPECT_LT((SE3::Exp(xi).Translation() - Vec3(1, 0, 0)).norm(), 1e-15);
  EXPECT_NEAR(SE3::Exp(xi).AngleRad(), 0.0, 1e-15);
  xi.setZero();
  xi[2] = 0.5;  // rotation about z
  EXPECT_NEAR(SE3::Exp(xi).AngleRad(), 0.5, 1e-12);
  EXPECT_NEAR(SE3::Exp(xi).TranslationNorm(), 0.0, 1e-15);
}

TEST(SE3, QuaternionConventionIsEigenWxyz) {
  // Eigen's constructor order is (w, x, y, z); 90 degrees about z.
  const Quat q(std::sqrt(0.5), 0, 0, std::sqrt(0.5));
  const SE3 T(q, Vec3::Zero());
  EXPECT_LT((T * Vec3(1, 0, 0) - Vec3(0, 1, 0)).norm(), 1e-12);
  // Canonical sign: w >= 0 and unit norm, whatever was passed in.
  const SE3 T2(Quat(-2 * q.w(), -2 * q.x(), -2 * q.y(), -2 * q.z()), Vec3::Zero());
  EXPECT_GE(T2.Quaternion().w(), 0.0);
  EXPECT_NEAR(T2.Quaternion().norm(), 1.0, 1e-15);
  EXPECT_LT((T2.Matrix() - T.Matrix()).norm(), 1e-12);
}

TEST(SE3, FromMatrixRejectsNonRigid) {
  Mat4 m = Mat4::Identity();
  m(0, 0) = 2.0;
  EXPECT_THROW(SE3::FromMatrix(m), Error);
  m = Mat4::Identity();
  m(3, 0) = 1.0;
  EXPECT_THROW(SE3::FromMatrix(m), Error);
  m = Mat4::Identity();
  m(1, 1) = std::nan("");
  EXPECT_THROW(SE3::FromMatrix(m), Error);
  m = Mat4::Identity();
  m(2, 2) = -1.0;  // a reflection
  EXPECT_THROW(SE3::FromMatrix(m), Error);
}

TEST(SE3, InterpolationEndpointsAndMidpoint) {
  const SE3 a = SE3::Trans(0, 0, 0);
  const SE3 b(so3::Exp(Vec3(0, 0, 1.0)), Vec3(2, 0, 0));
  EXPECT_LT((Interpolate(a, b, 0).Matrix() - a.Matrix()).norm(), 1e-12);
  EXPECT_LT((Interpolate(a, b, 1).Matrix() - b.Matrix()).norm(), 1e-12);
  const SE3 m = Interpolate(a, b, 0.5);
  EXPECT_NEAR(m.AngleRad(), 0.5, 1e-12);
  EXPECT_LT((m.Translation() - Vec3(1, 0, 0)).norm(), 1e-12);
  const SE3 g = Geodesic(a, b, 0.5);
  EXPECT_NEAR(g.AngleRad(), 0.5, 1e-12);
  EXPECT_LT((Geodesic(a, b, 1.0).Matrix() - b.Matrix()).norm(), 1e-10);
}

// A position that moves along a cubic in time is reproduced exactly from its two end poses and
// velocities; with the chord as both velocities the curve is the straight line of Interpolate.
TEST(SE3, InterpolationWithVelocitiesFollowsACubicAndReducesToTheLine) {
  const Vec3 c0(0.1, -0.2, 0.3), c1(0.5, 0.2, -0.1), c2(-0.4, 0.3, 0.2), c3(0.2, -0.1, 0.6);
  auto position = [&](double t) { return Vec3(c0 + t * c1 + t * t * c2 + t * t * t * c3); };
  auto velocity = [&](double t) { return Vec3(c1 + 2 * t * c2 + 3 * t * t * c3); };
  const double duration = 1.3;
  const SE3 a(so3::Exp(Vec3(0.1, 0, 0)), position(0));
  const SE3 b(so3::Exp(Vec3(0.1, 0.4, 0)), position(duration));
  for (double s : {0.0, 0.2, 0.5, 0.9, 1.0}) {
    const SE3 p = InterpolateWithVelocities(a, velocity(0), b, velocity(duration), duration, s);
    EXPECT_LT((p.Translation() - position(s * duration)).norm(), 1e-12) << s;
    EXPECT_LT((p.Rotation() - Interpolate(a, b, s).Rotation()).norm(), 1e-12) << s;
    const Vec3 chord = (b.Translation() - a.Translation()) / duration;
    const SE3 line = InterpolateWithVelocities(a, chord, b, chord, duration, s);
    EXPECT_LT((line.Matrix() - Interpolate(a, b, s).Matrix()).norm(), 1e-12) << s;
  }
  EXPECT_THROW(InterpolateWithVelocities(a, Vec3::Zero(), b, Vec3::Zero(), 0.0, 0.5), Error);
}

}  // namespace
}  // namespace nsl
