#include "nslslam/tracking/gicp.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "nslslam/tracking/tracker.h"
#include "scene_util.h"
#include "test_util.h"

namespace nsl::tracking {
namespace {

const PinholeCamera kCam(160, 160, 79.5, 59.5, 160, 120);

Vec6 RandomTangent(std::mt19937& rng, double s) {
  std::normal_distribution<double> n(0, s);
  Vec6 v;
  for (int i = 0; i < 6; ++i) v(i) = n(rng);
  return v;
}

TEST(Gicp, ResidualJacobianMatchesFiniteDifferences) {
  std::mt19937 rng(7);
  const SE3 T = SE3::Exp(RandomTangent(rng, 0.5));
  const Vec3 p(0.3, -0.7, 2.1), mu(0.1, 0.2, 1.9);
  Mat36 J;
  const Vec3 r0 = GicpResidual(T, p, mu, &J);
  const double h = 1e-6;
  for (int k = 0; k < 6; ++k) {
    Vec6 d = Vec6::Zero();
    d(k) = h;
    const Vec3 rp = GicpResidual(SE3::Exp(d) * T, p, mu, nullptr);
    const Vec3 rm = GicpResidual(SE3::Exp(-d) * T, p, mu, nullptr);
    EXPECT_LT(((rp - rm) / (2 * h) - J.col(k)).norm(), 1e-7) << "column " << k;
  }
  EXPECT_LT((r0 - (T * p - mu)).norm(), 1e-12);
}

// Random source/target pairs with random normalised covariances.
struct Problem {
  PreparedCloud source;
  GaussianSet target;
  std::vector<Correspondence> pairs;
  std::vector<Anchor> anchors;
};

Problem MakeProblem(uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1, 1);
  Problem pr;
  auto random_cov = [&]() {
    const Mat3f A = Mat3f::Random();
    return NormalizeCovariance(A * A.transpose() + 0.01f * Mat3f::Identity(), 1e-3f);
  };
  for (int i = 0; i < 40; ++i) {
    pr.source.points.emplace_back(u(rng), u(rng), 2 + u(rng));
    pr.source.covariances.push_back(random_cov());
    pr.target.means.push_back(pr.source.points.back() + 0.05f * Vec3f(u(rng), u(rng), u(rng)));
    pr.target.covariances.push_back(random_cov());
    pr.pairs.push_back(Correspondence{i, i});
    pr.anchors.push_back(Anchor{Vec3(u(rng), u(rng), 2 + u(rng)), Vec3(u(rng), u(rng), 2 + u(rng)),
                                0.5 + 0.5 * std::abs(u(rng))});
  }
  return pr;
}

TEST(Gicp, GeoGradientMatchesFiniteDifferences) {
  const Problem pr = MakeProblem(11);
  std::mt19937 rng(3);
  const SE3 T = SE3::Exp(RandomTangent(rng, 0.1));
  // With the weights M frozen at T, E(Exp(d) T) = E0 + 2 g^T d + d^T H d + O(d^3).
  const LinearSystem s = LinearizeGeo(pr.source, pr.target, pr.pairs, T, T);
  EXPECT_EQ(s.count, 40);
  const double h = 1e-6;
  for (int k = 0; k < 6; ++k) {
    Vec6 d = Vec6::Zero();
    d(k) = h;
    const double ep = LinearizeGeo(pr.source, pr.target, pr.pairs, SE3::Exp(d) * T, T).error;
    const double em = LinearizeGeo(pr.source, pr.target, pr.pairs, SE3::Exp(-d) * T, T).error;
    EXPECT_NEAR((ep - em) / (2 * h), 2 * s.g(k), 1e-5 * (1 + std::abs(s.g(k)))) << k;
  }
  // Per-point weights (the depth-noise model) scale each point's term: the gradient still matches.
  Problem weighted = pr;
  for (size_t i = 0; i < weighted.source.size(); ++i)
    weighted.source.weights.push_back(0.2f + 0.05f * static_cast<float>(i));
  const LinearSystem sw = LinearizeGeo(weighted.source, weighted.target, weighted.pairs, T, T);
  EXPECT_GT(std::abs(sw.error - s.error), 1e-3 * s.error);
  for (int k = 0; k < 6; ++k) {
    Vec6 d = Vec6::Zero();
    d(k) = h;
    const auto& w = weighted;
    const double ep = LinearizeGeo(w.source, w.target, w.pairs, SE3::Exp(d) * T, T).error;
    const double em = LinearizeGeo(w.source, w.target, w.pairs, SE3::Exp(-d) * T, T).error;
    EXPECT_NEAR((ep - em) / (2 * h), 2 * sw.g(k), 1e-5 * (1 + std::abs(sw.g(k)))) << k;
  }
  // The Gauss-Newton Hessian equals the second derivative of the frozen-weight model up to the
  // residual-curvature term; along a direction the quadratic model must agree to first order.
  for (int trial = 0; trial < 3; ++trial) {
    const Vec6 d = RandomTangent(rng, 1e-4);
    const double e = LinearizeGeo(pr.source, pr.target, pr.pairs, SE3::Exp(d) * T, T).error;
    const double model = s.error + 2 * s.g.dot(d) + d.dot(s.H * d);
    EXPECT_NEAR(e, model, 1e-6 * s.error + 1e-8);
  }
}

// Central differences of the anchor error along each left-multiplied tangent direction against
// the analytic gradient (the error is r^T W r, its gradient 2 g).
void ExpectAnchorGradientMatchesFiniteDifferences(const std::vector<Anchor>& anchors, const SE3& T,
                                                  const LinearSystem& s) {
  const double h = 1e-6;
  for (int k = 0; k < 6; ++k) {
    Vec6 d = Vec6::Zero();
    d(k) = h;
    const double ep = LinearizeAnchors(anchors, SE3::Exp(d) * T).error;
    const double em = LinearizeAnchors(anchors, SE3::Exp(-d) * T).error;
    EXPECT_NEAR((ep - em) / (2 * h), 2 * s.g(k), 1e-5 * (1 + std::abs(s.g(k)))) << k;
  }
}

TEST(Gicp, AnchorGradientMatchesFiniteDifferences) {
  const Problem pr = MakeProblem(12);
  std::mt19937 rng(4);
  const SE3 T = SE3::Exp(RandomTangent(rng, 0.2));
  const LinearSystem s = LinearizeAnchors(pr.anchors, T);
  double e_direct = 0;
  for (const auto& a : pr.anchors) e_direct += a.c * (T * a.a - a.b).squaredNorm();
  EXPECT_NEAR(s.error, e_direct, 1e-9 * e_direct);
  ExpectAnchorGradientMatchesFiniteDifferences(pr.anchors, T, s);
}

// With the colour exposure tied to the pose, the error is that of the points moved to the exposure
// at T; the gradient is first order in the frame's motion: exact along translations when the frame
// does not turn, otherwise within a few per cent of the gradient's scale (a 2 cm, 1.7 deg step).
TEST(Gicp, AnchorsSeenAtAnotherInstantMoveWithThePose) {
  const Problem pr = MakeProblem(14);
  std::mt19937 rng(6);
  const SE3 T = SE3::Exp(RandomTangent(rng, 0.2));
  for (const bool turning : {false, true}) {
    Vec6 motion;
    motion << (turning ? Vec3(0.02, -0.015, 0.01) : Vec3::Zero()), Vec3(0.01, 0.02, -0.005);
    AnchorExposure e;
    e.world_from_reference = T * SE3::Exp(-motion);
    e.gain = 0.6;
    e.rgb_from_depth = SE3::Exp(0.3 * motion).Inverse();
    const LinearSystem s = LinearizeAnchors(pr.anchors, T, &e);
    const SE3 X = e.ExposureAt(T) * e.rgb_from_depth;
    double e_direct = 0;
    for (const auto& a : pr.anchors) e_direct += a.c * (X * a.a - a.b).squaredNorm();
    EXPECT_NEAR(s.error, e_direct, 1e-9 * e_direct);
    const double h = 1e-6;
    for (int k = 0; k < 6; ++k) {
      Vec6 d = Vec6::Zero();
      d(k) = h;
      const double ep = LinearizeAnchors(pr.anchors, SE3::Exp(d) * T, &e).error;
      const double em = LinearizeAnchors(pr.anchors, SE3::Exp(-d) * T, &e).error;
      const double tol =
          turning || k < 3 ? 0.02 * s.g.cwiseAbs().maxCoeff() : 1e-5 * (1 + std::abs(s.g(k)));
      EXPECT_NEAR((ep - em) / (2 * h), 2 * s.g(k), tol) << k << (turning ? " turning" : "");
    }
    // Gain 0 is the fixed point.
    e.gain = 0;
    e.rgb_from_depth = SE3();
    const LinearSystem fixed = LinearizeAnchors(pr.anchors, T, &e);
    const LinearSystem plain = LinearizeAnchors(pr.anchors, T);
    EXPECT_LT((fixed.g - plain.g).norm(), 1e-9 * (1 + plain.g.norm()));
  }
}

// With the depth-noise model an anchor's residual is weighted by c * info: the error and the
// gradient are those of r^T (c info) r.
TEST(Gicp, AnisotropicAnchorWeightsMatchTheirErrorAndFiniteDifferences) {
  Problem pr = MakeProblem(13);
  std::mt19937 rng(5);
  for (auto& a : pr.anchors) {
    const Vec3 ray = a.a.normalized();
    a.info = Mat3::Identity() - 0.99 * ray * ray.transpose();  // depth 100x less certain
    a.has_info = true;
  }
  const SE3 T = SE3::Exp(RandomTangent(rng, 0.2));
  const LinearSystem s = LinearizeAnchors(pr.anchors, T);
  double e_direct = 0;
  for (const auto& a : pr.anchors) {
    const Vec3 r = T * a.a - a.b;
    e_direct += a.c * r.dot(a.info * r);
  }
  EXPECT_NEAR(s.error, e_direct, 1e-9 * e_direct);
  ExpectAnchorGradientMatchesFiniteDifferences(pr.anchors, T, s);
}

TEST(Gicp, AdaptiveAlphaIsClippedTraceRatio) {
  const Mat6 Hg = 50.0 * Mat6::Identity();
  EXPECT_DOUBLE_EQ(AdaptiveAlpha(Hg, 2.0 * Mat6::Identity(), 1e-3, 1e3), 25.0);
  EXPECT_DOUBLE_EQ(AdaptiveAlpha(Hg, 1e-6 * Mat6::Identity(), 1e-3, 1e3), 1e3);
  EXPECT_DOUBLE_EQ(AdaptiveAlpha(1e-9 * Mat6::Identity(), Mat6::Identity(), 1e-3, 1e3), 1e-3);
  EXPECT_DOUBLE_EQ(AdaptiveAlpha(Hg, Mat6::Zero(), 1e-3, 1e3), 1e-3);
}

TEST(Gicp, RecoversKnownTransformBetweenTwoDepthFrames) {
  const test::BoxScene scene;
  const SE3 pose_a = SE3::Trans(0.1, 0.0, -0.2);
  const SE3 b_in_a = SE3::Exp((Vec6() << 0.02, -0.04, 0.015, 0.06, -0.03, 0.05).finished());
  const SE3 pose_b = pose_a * b_in_a;
  DepthImage da, db;
  scene.Render(kCam, pose_a, &da);
  scene.Render(kCam, pose_b, &db);
  CloudOptions target_opts;
  target_opts.pixel_stride = 1;
  target_opts.voxel_size = 0.02;
  CloudOptions source_opts;
  source_opts.pixel_stride = 2;
  source_opts.voxel_size = 0.04;
  ThreadPool pool(2);
  const PreparedCloud target =
      TransformCloud(PrepareDepthCloud(da, nullptr, kCam, target_opts, &pool), pose_a);
  const PreparedCloud source = PrepareDepthCloud(db, nullptr, kCam, source_opts, &pool);
  ASSERT_GT(source.size(), 500u);
  GicpOptions go;
  // The start is not a motion model's prediction here: no prior towards it.
  go.motion_prior_ratio = 0;
  AlignOptions ao;
  ao.gates = go.Gates(false);
  const PreparedTarget prepared(CloudSnapshot(target), ao.gates);
  // Start from pose_a (the motion is unknown to the solver).
  const GicpResult r = AlignGicp(source, prepared, {}, pose_a, go, ao, &pool);
  const SE3 err = pose_b.Inverse() * r.world_from_source;
  EXPECT_TRUE(r.converged);
  EXPECT_LT(err.TranslationNorm(), 2e-3) << err.Translation().transpose();
  EXPECT_LT(err.AngleRad() * 180 / M_PI, 0.1);
  EXPECT_GT(r.inlier_ratio, 0.8);
  // Hinted searches (what every iteration after the first uses) return the plain search's result.
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> pick(0, static_cast<int>(target.size()) - 1);
  for (double gate : ao.gates) {
    for (size_t i = 0; i < source.size(); ++i) {
      const Vec3f q = (pose_a * source.points[i].cast<double>()).cast<float>();
      const Neighbor ref = prepared.Nearest(q, gate);
      for (int hint : {-1, pick(rng), ref.index}) {
        const Neighbor a = prepared.Nearest(q, gate, hint);
        ASSERT_EQ(a.index, ref.index) << "gate " << gate << " point " << i << " hint " << hint;
        ASSERT_EQ(a.squared_distance, ref.squared_distance);
      }
    }
  }
  // Same result on one thread (fixed reduction blocks).
  ThreadPool one(1);
  const GicpResult r1 = AlignGicp(source, prepared, {}, pose_a, go, ao, &one);
  EXPECT_EQ(r1.iterations, r.iterations);
  EXPECT_LT((r1.world_from_source.Matrix() - r.world_from_source.Matrix()).norm(), 1e-12);
}

TEST(Gicp, HintedNearestEqualsBruteForce) {
  // Hints close to the query take the neighbour-list path (no cell visited), far ones the
  // searches: both must give the brute-force nearest within the gate, bit for bit. Random points
  // with duplicates (ties), a dense surface-like grid, and a target smaller than the lists.
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(-0.5f, 0.5f);
  std::normal_distribution<float> jitter(0.0f, 0.006f);
  std::vector<std::vector<Vec3f>> sets(3);
  for (int i = 0; i < 3000; ++i) sets[0].emplace_back(u(rng), u(rng), 0.3f * u(rng));
  for (int i = 0; i < 150; ++i)
    sets[0][static_cast<size_t>(1500 + i)] = sets[0][static_cast<size_t>(i)];
  for (int y = 0; y < 50; ++y)
    for (int x = 0; x < 50; ++x)
      sets[1].emplace_back(0.013f * x, 0.013f * y, 1.0f + 0.002f * ((x * 7 + y * 3) % 5));
  for (int i = 0; i < 7; ++i) sets[2].emplace_back(0.01f * i, 0.02f * (i % 3), 0.0f);
  const std::vector<double> gates = {0.06, 0.03, 0.12};  // not sorted on purpose
  ThreadPool pool(2);
  for (const auto& pts : sets) {
    auto snap = std::make_shared<MapSnapshot>();
    snap->gaussians.means = pts;
    snap->gaussians.covariances.assign(pts.size(), Mat3f::Identity());
    const PreparedTarget prepared(snap, gates, &pool);
    std::uniform_int_distribution<int> pick(0, static_cast<int>(pts.size()) - 1);
    for (const Vec3f& bad : {Vec3f(NAN, 0, 0), Vec3f(0, INFINITY, 0)})
      for (int hint : {-1, 0}) EXPECT_EQ(prepared.Nearest(bad, 0.12, hint).index, -1);
    for (int t = 0; t < 3000; ++t) {
      const Vec3f& base = pts[static_cast<size_t>(pick(rng))];
      const float s = t % 3 == 0 ? 4.0f : 1.0f;  // some queries far from every point
      const Vec3f q = base + s * Vec3f(jitter(rng), jitter(rng), jitter(rng));
      for (double gate : gates) {
        const Neighbor ref = BruteForceNearest(pts, q, static_cast<float>(gate));
        Neighbor two[2];
        const int n2 = BruteForceKNearest(pts, q, 2, std::numeric_limits<float>::infinity(), two);
        std::vector<int> hints = {-1, pick(rng), two[0].index};
        if (n2 == 2) hints.push_back(two[1].index);
        for (int hint : hints) {
          const Neighbor a = prepared.Nearest(q, gate, hint);
          ASSERT_EQ(a.index, ref.index) << "gate " << gate << " query " << t << " hint " << hint;
          ASSERT_EQ(a.squared_distance, ref.squared_distance);
        }
      }
    }
  }
}

TEST(Gicp, AnchorsFixTheFreeDirectionsOfAPlane) {
  // Facing one flat wall GICP cannot see in-plane motion; correct anchors can.
  test::BoxScene scene;
  scene.only_back_wall = true;
  const SE3 truth = SE3::Trans(0.08, -0.05, 0.02);
  DepthImage da, db;
  scene.Render(kCam, SE3(), &da);
  scene.Render(kCam, truth, &db);
  CloudOptions o;
  o.pixel_stride = 2;
  o.voxel_size = 0.04;
  ThreadPool pool(2);
  const PreparedCloud target = PrepareDepthCloud(da, nullptr, kCam, o, &pool);
  const PreparedCloud source = PrepareDepthCloud(db, nullptr, kCam, o, &pool);
  GicpOptions go;
  AlignOptions ao;
  ao.gates = go.Gates(false);
  const PreparedTarget prepared(CloudSnapshot(target), ao.gates);
  const GicpResult plain = AlignGicp(source, prepared, {}, SE3(), go, ao, &pool);
  // Without anchors the in-plane error stays (about the full 9.4 cm of in-plane motion).
  EXPECT_GT((truth.Inverse() * plain.world_from_source).TranslationNorm(), 0.05);
  std::vector<Anchor> anchors;
  for (int i = 0; i < 12; ++i) {
    const Vec3 b(-1.5 + 0.25 * i, 0.8 * std::sin(i), scene.room_hi.z());
    anchors.push_back(Anchor{truth.Inverse() * b, b, 0.8});
  }
  ao.use_anchors = true;
  const GicpResult with = AlignGicp(source, prepared, anchors, SE3(), go, ao, &pool);
  EXPECT_LT((truth.Inverse() * with.world_from_source).TranslationNorm(), 2e-3);
  EXPECT_EQ(with.anchors_used, 12);
  EXPECT_GE(with.alpha, 1e-3);
  EXPECT_LE(with.alpha, 1e3);
}

// alpha_scale multiplies the adaptive alpha (the sensitivity sweep's factor): the same alignment
// with the scale doubled uses twice the weight, and a scale of 0 is refused naming the field.
TEST(Gicp, AlphaScaleMultipliesTheAdaptiveAlpha) {
  test::BoxScene scene;
  const SE3 truth = SE3::Trans(0.03, -0.02, 0.01);
  DepthImage da, db;
  scene.Render(kCam, SE3(), &da);
  scene.Render(kCam, truth, &db);
  CloudOptions o;
  o.pixel_stride = 2;
  o.voxel_size = 0.04;
  ThreadPool pool(2);
  const PreparedCloud target = PrepareDepthCloud(da, nullptr, kCam, o, &pool);
  const PreparedCloud source = PrepareDepthCloud(db, nullptr, kCam, o, &pool);
  GicpOptions go;
  AlignOptions ao;
  ao.gates = go.Gates(false);
  ao.use_anchors = true;
  const PreparedTarget prepared(CloudSnapshot(target), ao.gates);
  std::vector<Anchor> anchors;
  for (int i = 0; i < 12; ++i) {
    const Vec3 b(-1.5 + 0.25 * i, 0.8 * std::sin(i), scene.room_hi.z());
    anchors.push_back(Anchor{truth.Inverse() * b, b, 0.8});
  }
  const GicpResult one = AlignGicp(source, prepared, anchors, SE3(), go, ao, &pool);
  ao.alpha_scale = 2.0;
  const GicpResult two = AlignGicp(source, prepared, anchors, SE3(), go, ao, &pool);
  ao.alpha_scale = 0.5;
  const GicpResult half = AlignGicp(source, prepared, anchors, SE3(), go, ao, &pool);
  ASSERT_GT(one.alpha, 0);
  // Both converge to the truth, so the last linearisations (and their traces) agree closely.
  EXPECT_NEAR(two.alpha / one.alpha, 2.0, 0.02);
  EXPECT_NEAR(half.alpha / one.alpha, 0.5, 0.005);
  // A fixed alpha is used as given.
  ao.fixed_alpha = 3.0;
  EXPECT_DOUBLE_EQ(AlignGicp(source, prepared, anchors, SE3(), go, ao, &pool).alpha, 3.0);
  ao.alpha_scale = 0;
  EXPECT_THROW(AlignGicp(source, prepared, anchors, SE3(), go, ao, &pool), Error);
  for (double bad : {0.0, -1.0, std::numeric_limits<double>::quiet_NaN()}) {
    TrackerConfig c;
    c.anchor.alpha_scale = bad;
    test::ExpectErrorContaining([&] { c.Validate(); }, {"anchor.alpha_scale must be positive"});
  }
}

}  // namespace
}  // namespace nsl::tracking
