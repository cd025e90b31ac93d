#include "factors.h"

#include <gtest/gtest.h>

#include <random>
#include <vector>

namespace nsl::backend {
namespace {

SE3 RandomPose(std::mt19937& rng, double rot, double trans) {
  std::normal_distribution<double> n(0, 1);
  Vec6 xi;
  for (int k = 0; k < 6; ++k) xi[k] = n(rng) * (k < 3 ? rot : trans);
  return SE3::Exp(xi);
}

// Central differences of a cost function along each block's tangent (pose blocks: Exp(d) * T;
// others: additive), against its analytic Jacobians (pose blocks: the first 6 columns, the 7th
// zero).
void ExpectJacobiansMatch(const ceres::CostFunction& cost, std::vector<std::vector<double>> blocks,
                          const std::vector<bool>& is_pose, double tolerance) {
  const int nr = cost.num_residuals();
  const auto& sizes = cost.parameter_block_sizes();
  ASSERT_EQ(sizes.size(), blocks.size());
  std::vector<const double*> params;
  for (auto& b : blocks) params.push_back(b.data());
  std::vector<std::vector<double>> jac(blocks.size());
  std::vector<double*> jac_ptr;
  for (size_t b = 0; b < blocks.size(); ++b) {
    jac[b].assign(static_cast<size_t>(nr * sizes[b]), NAN);
    jac_ptr.push_back(jac[b].data());
  }
  std::vector<double> r0(static_cast<size_t>(nr));
  ASSERT_TRUE(cost.Evaluate(params.data(), r0.data(), jac_ptr.data()));
  const Se3Manifold se3;
  const double h = 1e-6;
  for (size_t b = 0; b < blocks.size(); ++b) {
    const int tangent = is_pose[b] ? 6 : sizes[b];
    if (is_pose[b]) {
      for (int r = 0; r < nr; ++r) EXPECT_EQ(jac[b][static_cast<size_t>(r * 7 + 6)], 0.0);
    }
    for (int k = 0; k < tangent; ++k) {
      std::vector<double> rp(static_cast<size_t>(nr)), rm(static_cast<size_t>(nr));
      for (int sign : {1, -1}) {
        std::vector<double> moved = blocks[b];
        if (is_pose[b]) {
          double d[6] = {0, 0, 0, 0, 0, 0};
          d[k] = sign * h;
          se3.Plus(blocks[b].data(), d, moved.data());
        } else {
          moved[static_cast<size_t>(k)] += sign * h;
        }
        std::vector<const double*> p2 = params;
        p2[b] = moved.data();
        ASSERT_TRUE(cost.Evaluate(p2.data(), sign > 0 ? rp.data() : rm.data(), nullptr));
      }
      for (int r = 0; r < nr; ++r) {
        const double fd = (rp[static_cast<size_t>(r)] - rm[static_cast<size_t>(r)]) / (2 * h);
        const double an = jac[b][static_cast<size_t>(r * sizes[b] + k)];
        EXPECT_NEAR(an, fd, tolerance * std::max(1.0, std::abs(fd)))
            << "block " << b << ", tangent " << k << ", residual " << r;
      }
    }
  }
}

std::vector<double> Params(const SE3& T) {
  std::vector<double> p(7);
  PoseToParams(T, p.data());
  return p;
}

TEST(Factors, PoseParamsRoundTripAndManifoldIsConsistent) {
  std::mt19937 rng(1);
  const Se3Manifold m;
  for (int i = 0; i < 20; ++i) {
    const SE3 T = RandomPose(rng, 1.0, 2.0), U = RandomPose(rng, 1.0, 2.0);
    const std::vector<double> x = Params(T), y = Params(U);
    EXPECT_TRUE(PoseFromParams(x.data()).Matrix().isApprox(T.Matrix(), 1e-12));
    double d[6], back[7];
    m.Minus(y.data(), x.data(), d);
    m.Plus(x.data(), d, back);
    EXPECT_TRUE(PoseFromParams(back).Matrix().isApprox(U.Matrix(), 1e-9));
  }
}

TEST(Factors, Se3LeftJacobianMatchesTheExponential) {
  std::mt19937 rng(2);
  for (double scale : {1e-4, 0.03, 0.3, 1.5}) {
    Vec6 xi;
    std::normal_distribution<double> n(0, scale);
    for (int k = 0; k < 6; ++k) xi[k] = n(rng);
    const Mat6 J = Se3LeftJacobian(xi);
    EXPECT_TRUE((J * Se3LeftJacobianInverse(xi)).isApprox(Mat6::Identity(), 1e-9)) << scale;
    // Exp(xi + d) ~= Exp(J d) Exp(xi), by central differences.
    const double h = 1e-6;
    for (int k = 0; k < 6; ++k) {
      Vec6 d = Vec6::Zero();
      d[k] = h;
      const Vec6 fd = ((SE3::Exp(xi + d) * SE3::Exp(xi).Inverse()).Log() -
                       (SE3::Exp(xi - d) * SE3::Exp(xi).Inverse()).Log()) /
                      (2 * h);
      EXPECT_TRUE(fd.isApprox(J.col(k), 1e-6)) << "scale " << scale << " column " << k << "\n"
                                               << fd.transpose() << "\n"
                                               << J.col(k).transpose();
    }
  }
}

TEST(Factors, ReprojectionJacobiansMatchFiniteDifferences) {
  std::mt19937 rng(3);
  const PinholeCamera cam(525, 520, 319.5, 239.5, 640, 480);
  for (int i = 0; i < 10; ++i) {
    const SE3 T = RandomPose(rng, 0.5, 1.0);
    const Vec3 L = T * Vec3(0.3 * (i % 3 - 1), -0.2, 1.0 + 0.3 * i);
    const ReprojectionCost cost(cam, Vec2(300, 200), 1.5);
    ExpectJacobiansMatch(cost, {Params(T), {L.x(), L.y(), L.z()}}, {true, false}, 1e-5);
    // The pixel taken by a camera moved from the pose's (a colour exposure 15 ms later).
    const SE3 rgb_from_cam =
        SE3::Exp((Vec6() << 0.03, -0.02, 0.01, 0.004, 0.002, -0.003).finished());
    const ReprojectionCost moved(cam, Vec2(300, 200), 1.5, rgb_from_cam);
    ExpectJacobiansMatch(moved, {Params(T), {L.x(), L.y(), L.z()}}, {true, false}, 1e-5);
  }
}

TEST(Factors, ReprojectionFromAMovedCameraProjectsThroughIt) {
  const PinholeCamera cam(525, 520, 319.5, 239.5, 640, 480);
  const SE3 T = SE3::Trans(0.1, 0.2, -0.3);
  const SE3 rgb_from_cam = SE3::Exp((Vec6() << 0.02, 0.01, 0.0, 0.01, 0.0, 0.0).finished());
  const Vec3 L(0.4, -0.1, 2.0);
  const Vec2 px = cam.Project(rgb_from_cam * (T.Inverse() * L));
  const ReprojectionCost cost(cam, px, 1.0, rgb_from_cam);
  const std::vector<double> pose = Params(T), landmark = {L.x(), L.y(), L.z()};
  const double* params[] = {pose.data(), landmark.data()};
  double r[2];
  ASSERT_TRUE(cost.Evaluate(params, r, nullptr));
  EXPECT_NEAR(r[0], 0, 1e-9);
  EXPECT_NEAR(r[1], 0, 1e-9);
  const ReprojectionCost plain(cam, px, 1.0);
  ASSERT_TRUE(plain.Evaluate(params, r, nullptr));
  EXPECT_GT(std::hypot(r[0], r[1]), 5.0);  // the move is several pixels
}

TEST(Factors, RangeJacobiansMatchFiniteDifferences) {
  std::mt19937 rng(4);
  for (int i = 0; i < 10; ++i) {
    const SE3 T = RandomPose(rng, 0.5, 1.0);
    const Vec3 L = T * Vec3(0.1 * i, 0.2, 1.5);
    const RangeCost cost(1.4, 0.01);
    ExpectJacobiansMatch(cost, {Params(T), {L.x(), L.y(), L.z()}}, {true, false}, 1e-5);
  }
}

TEST(Factors, RelativePoseJacobiansMatchFiniteDifferences) {
  std::mt19937 rng(5);
  Mat6 S = Mat6::Identity();
  S.diagonal() << 50, 60, 70, 20, 25, 30;
  S(0, 3) = 4;
  for (double noise : {0.0, 0.05, 0.4}) {
    const SE3 Ti = RandomPose(rng, 0.8, 1.0), Tj = RandomPose(rng, 0.8, 1.0);
    // A measurement near the true relative pose (a residual of about `noise`).
    const SE3 Z = (Ti.Inverse() * Tj) * RandomPose(rng, noise, noise);
    const RelativePoseCost cost(Z, S);
    ExpectJacobiansMatch(cost, {Params(Ti), Params(Tj)}, {true, true}, 1e-5);
    double r[6];
    const std::vector<double> pi = Params(Ti), pj = Params(Tj);
    const double* p[2] = {pi.data(), pj.data()};
    ASSERT_TRUE(cost.Evaluate(p, r, nullptr));
    if (noise == 0.0) {
      EXPECT_LT(Eigen::Map<Vec6>(r).norm(), 1e-9);
    }
  }
}

}  // namespace
}  // namespace nsl::backend
