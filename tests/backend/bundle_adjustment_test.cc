#include "nslslam/backend/bundle_adjustment.h"

#include <gtest/gtest.h>

#include <random>

#include "nslslam/core/error.h"

namespace nsl::backend {
namespace {

const PinholeCamera kCam(400, 400, 319.5, 239.5, 640, 480);

// A synthetic scene with known ground truth: keyframes along a curve looking at a cloud of
// landmarks 1.5-4 m ahead, every landmark in view observed with pixel noise and a range.
struct Scene {
  std::vector<SE3> poses;
  std::vector<Vec3> landmarks;
  BaProblem problem;

  Scene(int keyframes, int landmarks_n, double pixel_noise, double range_noise, uint64_t seed) {
    std::mt19937 rng(static_cast<unsigned>(seed));
    std::normal_distribution<double> n(0, 1);
    std::uniform_real_distribution<double> u(-1, 1);
    for (int k = 0; k < keyframes; ++k) {
      const double s = 0.15 * k;
      poses.push_back(SE3(so3::Exp(Vec3(0.02 * std::sin(s), 0.25 * s, 0.01 * s)),
                          Vec3(0.3 * s, 0.05 * std::sin(2 * s), 0.1 * s)));
    }
    for (int j = 0; j < landmarks_n; ++j)
      landmarks.push_back(Vec3(2.5 * u(rng) + 0.6, 1.2 * u(rng), 2.75 + 1.25 * u(rng)));
    problem.camera = kCam;
    problem.landmarks = landmarks;
    problem.poses = poses;
    for (int k = 0; k < keyframes; ++k)
      for (int j = 0; j < landmarks_n; ++j) {
        const Vec3 p = poses[static_cast<size_t>(k)].Inverse() * landmarks[static_cast<size_t>(j)];
        if (p.z() < 0.5) continue;
        const Vec2 px = kCam.Project(p);
        if (!kCam.InImage(px)) continue;
        BaObservation o;
        o.keyframe = k;
        o.landmark = j;
        o.pixel = px + pixel_noise * Vec2(n(rng), n(rng));
        o.range = p.norm() * (1 + range_noise * n(rng));
        problem.observations.push_back(o);
      }
  }
};

double MaxPoseError(const std::vector<SE3>& a, const std::vector<SE3>& b) {
  double e = 0;
  for (size_t k = 0; k < a.size(); ++k) e = std::max(e, (a[k].Inverse() * b[k]).TranslationNorm());
  return e;
}

TEST(BundleAdjustment, RecoversNoisyPosesAndLandmarks) {
  Scene s(10, 300, 0.5, 0.002, 1);
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0, 1);
  // The first keyframe holds the gauge; the others start 3 cm / 1.5 deg off, landmarks 5 cm off.
  s.problem.fixed.assign(s.poses.size(), false);
  s.problem.fixed[0] = true;
  for (size_t k = 1; k < s.poses.size(); ++k) {
    Vec6 d;
    for (int i = 0; i < 6; ++i) d[i] = n(rng) * (i < 3 ? 0.026 : 0.03);
    s.problem.poses[k] = SE3::Exp(d) * s.poses[k];
  }
  for (Vec3& L : s.problem.landmarks) L += 0.05 * Vec3(n(rng), n(rng), n(rng));
  const double before = MaxPoseError(s.problem.poses, s.poses);
  ASSERT_GT(before, 0.03);
  const BaResult r = SolveBundleAdjustment(s.problem, BaOptions());
  EXPECT_TRUE(r.converged) << r.message;
  EXPECT_LT(r.final_cost, 0.01 * r.initial_cost);
  EXPECT_LT(MaxPoseError(r.poses, s.poses), 0.003) << "before: " << before;
  double lm = 0;
  for (size_t j = 0; j < s.landmarks.size(); ++j) lm += (r.landmarks[j] - s.landmarks[j]).norm();
  EXPECT_LT(lm / static_cast<double>(s.landmarks.size()), 0.01);
  EXPECT_TRUE(r.poses[0].Matrix().isApprox(s.poses[0].Matrix(), 1e-12));  // fixed
}

TEST(BundleAdjustment, TheRobustLossIgnoresGrossOutliers) {
  Scene s(8, 250, 0.5, 0.002, 2);
  s.problem.fixed.assign(s.poses.size(), false);
  s.problem.fixed[0] = s.problem.fixed[1] = true;
  // One observation in ten is a wrong match: 40-80 px off, its range 30 % off.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(40, 80);
  for (size_t i = 0; i < s.problem.observations.size(); i += 10) {
    s.problem.observations[i].pixel += Vec2(u(rng), -u(rng));
    s.problem.observations[i].range *= 1.3;
  }
  for (size_t k = 2; k < s.poses.size(); ++k)
    s.problem.poses[k] = SE3::Trans(0.02, -0.02, 0.03) * s.poses[k];
  for (auto loss : {RobustLoss::kHuber, RobustLoss::kCauchy}) {
    BaOptions o;
    o.loss = loss;
    o.max_iterations = 50;
    const BaResult r = SolveBundleAdjustment(s.problem, o);
    EXPECT_LT(MaxPoseError(r.poses, s.poses), 0.01) << ToName(loss) << ": " << r.message;
  }
}

// Keypoints from coarse pyramid levels are located less precisely and weigh less: one keyframe's
// observations of half the landmarks are 4 px off; with their scale 8 the pose stays near the
// truth, weighted like the rest it moves.
TEST(BundleAdjustment, CoarseKeypointsWeighLess) {
  Scene s(4, 200, 0.0, 0.0, 5);
  s.problem.fixed.assign(s.poses.size(), false);
  s.problem.fixed[0] = s.problem.fixed[1] = true;
  for (BaObservation& o : s.problem.observations)
    if (o.keyframe == 3 && o.landmark % 2 == 0) o.pixel += Vec2(4, 0);
  auto error = [&](double scale) {
    BaProblem p = s.problem;
    for (BaObservation& o : p.observations)
      if (o.keyframe == 3 && o.landmark % 2 == 0) o.pixel_scale = scale;
    BaOptions opt;
    opt.loss_scale = 100;  // no robust down-weighting: the scale alone decides
    const BaResult r = SolveBundleAdjustment(p, opt);
    return (s.poses[3].Inverse() * r.poses[3]).TranslationNorm();
  };
  const double equal = error(1.0), coarse = error(8.0);
  EXPECT_GT(equal, 0.002);
  EXPECT_LT(coarse, 0.25 * equal) << "equal " << equal;
}

// A pose graph: a loop of keyframes with drifting odometry and one loop-closure edge; the loop
// pulls the far end back.
TEST(BundleAdjustment, APoseGraphWithALoopClosureRemovesDrift) {
  std::vector<SE3> truth;
  const int n = 24;
  for (int k = 0; k < n; ++k) {
    const double a = 2 * M_PI * k / n;
    truth.push_back(SE3(so3::Exp(Vec3(0, a, 0)), Vec3(2 * std::sin(a), 0, 2 - 2 * std::cos(a))));
  }
  BaProblem p;
  p.camera = kCam;
  p.fixed.assign(n, false);
  p.fixed[0] = true;
  // Odometry with a small bias each step: drift accumulates along the loop.
  const SE3 bias = SE3::Exp((Vec6() << 0.004, 0.006, 0.0, 0.01, 0.0, 0.008).finished());
  p.poses.push_back(truth[0]);
  Mat6 info = Mat6::Identity() * 100;
  for (int k = 0; k + 1 < n; ++k) {
    const SE3 z =
        truth[static_cast<size_t>(k)].Inverse() * truth[static_cast<size_t>(k + 1)] * bias;
    p.relative_poses.push_back({k, k + 1, z, info});
    p.poses.push_back(p.poses.back() * z);
  }
  const double drift = (truth.back().Inverse() * p.poses.back()).TranslationNorm();
  ASSERT_GT(drift, 0.1);
  // The loop: the last keyframe seen again from the first, measured exactly.
  p.relative_poses.push_back({0, n - 1, truth[0].Inverse() * truth.back(), info * 10});
  const BaResult r = SolveBundleAdjustment(p, BaOptions());
  EXPECT_TRUE(r.converged) << r.message;
  EXPECT_LT((truth.back().Inverse() * r.poses.back()).TranslationNorm(), 0.1 * drift);
  EXPECT_LT(MaxPoseError(r.poses, truth), 0.5 * drift);
}

TEST(BundleAdjustment, BadInputIsAnError) {
  Scene s(3, 20, 0.0, 0.0, 4);
  BaProblem p = s.problem;
  p.observations[0].landmark = 999;
  EXPECT_THROW(SolveBundleAdjustment(p, BaOptions()), Error);
  p = s.problem;
  p.poses[1] = SE3(Quat::Identity(), Vec3(NAN, 0, 0));
  EXPECT_THROW(SolveBundleAdjustment(p, BaOptions()), Error);
  p = s.problem;
  p.fixed = {true};
  EXPECT_THROW(SolveBundleAdjustment(p, BaOptions()), Error);
  p = s.problem;
  p.observations[0].pixel_scale = 0;
  EXPECT_THROW(SolveBundleAdjustment(p, BaOptions()), Error);
  BaOptions o;
  o.pixel_sigma = 0;
  EXPECT_THROW(SolveBundleAdjustment(s.problem, o), Error);
  try {
    o = BaOptions();
    o.max_iterations = 0;
    SolveBundleAdjustment(s.problem, o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("max_iterations"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace nsl::backend
