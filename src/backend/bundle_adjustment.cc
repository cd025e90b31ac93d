#include "nslslam/backend/bundle_adjustment.h"

#include <memory>

#include "factors.h"
#include "nslslam/core/error.h"
#include "nslslam/core/timer.h"

namespace nsl::backend {

void BaOptions::Validate() const {
  Require(max_iterations >= 1, "max_iterations must be at least 1, got ", max_iterations);
  Require(std::isfinite(pixel_sigma) && pixel_sigma > 0, "pixel_sigma must be positive");
  Require(std::isfinite(loss_scale) && loss_scale > 0, "loss_scale must be positive");
  Require(std::isfinite(range_sigma_1m) && range_sigma_1m > 0, "range_sigma_1m must be positive");
  Require(std::isfinite(function_tolerance) && function_tolerance > 0,
          "function_tolerance must be positive");
  Require(threads >= 1, "threads must be at least 1");
}

namespace {

void CheckProblem(const BaProblem& p) {
  const int n = static_cast<int>(p.poses.size());
  Require(p.fixed.empty() || p.fixed.size() == p.poses.size(),
          "bundle adjustment: ", p.fixed.size(), " fixed flags for ", n, " keyframes");
  for (const SE3& T : p.poses) Require(T.AllFinite(), "bundle adjustment: a non-finite pose");
  for (const Vec3& L : p.landmarks)
    Require(L.allFinite(), "bundle adjustment: a non-finite landmark");
  const int m = static_cast<int>(p.landmarks.size());
  for (const BaObservation& o : p.observations) {
    Require(o.keyframe >= 0 && o.keyframe < n && o.landmark >= 0 && o.landmark < m,
            "bundle adjustment: observation of landmark ", o.landmark, " by keyframe ", o.keyframe,
            " out of range");
    Require(o.pixel.allFinite() && o.rgb_from_cam.AllFinite(),
            "bundle adjustment: a non-finite pixel or pixel camera");
    Require(std::isfinite(o.pixel_scale) && o.pixel_scale > 0,
            "bundle adjustment: pixel_scale must be positive, got ", o.pixel_scale);
  }
  for (const BaRelativePose& r : p.relative_poses) {
    Require(r.i >= 0 && r.i < n && r.j >= 0 && r.j < n && r.i != r.j,
            "bundle adjustment: relative pose ", r.i, " -> ", r.j, " out of range");
    Require(r.i_from_j.AllFinite() && r.sqrt_information.allFinite(),
            "bundle adjustment: a non-finite relative pose");
  }
}

ceres::LossFunction* MakeLoss(const BaOptions& o) {
  // Residuals are in sigmas, so the scale is too.
  switch (o.loss) {
    case RobustLoss::kHuber:
      return new ceres::HuberLoss(o.loss_scale);
    case RobustLoss::kCauchy:
      return new ceres::CauchyLoss(o.loss_scale);
  }
  return nullptr;
}

}  // namespace

BaResult SolveBundleAdjustment(const BaProblem& p, const BaOptions& o) {
  o.Validate();
  p.camera.Validate("bundle adjustment camera");
  CheckProblem(p);
  const Stopwatch clock;
  BaResult res;
  const size_t n = p.poses.size();
  std::vector<double> poses(kPoseSize * n);
  for (size_t k = 0; k < n; ++k) PoseToParams(p.poses[k], &poses[kPoseSize * k]);
  std::vector<double> landmarks(3 * p.landmarks.size());
  for (size_t k = 0; k < p.landmarks.size(); ++k)
    Eigen::Map<Vec3>{&landmarks[3 * k]} = p.landmarks[k];

  // The problem owns the cost and loss functions (Ceres' default); the manifold is shared.
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  Se3Manifold manifold;
  auto pose = [&](int k) { return &poses[static_cast<size_t>(kPoseSize * k)]; };
  std::vector<bool> used(n, false);
  for (const BaObservation& ob : p.observations) {
    double* L = &landmarks[static_cast<size_t>(3 * ob.landmark)];
    problem.AddResidualBlock(
        new ReprojectionCost(p.camera, ob.pixel, o.pixel_sigma * ob.pixel_scale, ob.rgb_from_cam),
        MakeLoss(o), pose(ob.keyframe), L);
    if (std::isfinite(ob.range) && ob.range > 0) {
      const double sigma = o.range_sigma_1m * std::max(ob.range * ob.range, 0.01);
      problem.AddResidualBlock(new RangeCost(ob.range, sigma), MakeLoss(o), pose(ob.keyframe), L);
    }
    used[static_cast<size_t>(ob.keyframe)] = true;
  }
  for (const BaRelativePose& r : p.relative_poses) {
    problem.AddResidualBlock(new RelativePoseCost(r.i_from_j, r.sqrt_information), nullptr,
                             pose(r.i), pose(r.j));
    used[static_cast<size_t>(r.i)] = used[static_cast<size_t>(r.j)] = true;
  }
  for (size_t k = 0; k < n; ++k) {
    if (!used[k]) continue;  // a keyframe without factors stays where it is
    problem.SetManifold(pose(static_cast<int>(k)), &manifold);
    if (!p.fixed.empty() && p.fixed[k])
      problem.SetParameterBlockConstant(pose(static_cast<int>(k)));
  }

  res.poses = p.poses;
  res.landmarks = p.landmarks;
  if (problem.NumResidualBlocks() > 0) {
    ceres::Solver::Options so;
    so.max_num_iterations = o.max_iterations;
    so.function_tolerance = o.function_tolerance;
    so.num_threads = o.threads;
    so.linear_solver_type =
        p.landmarks.empty() ? ceres::SPARSE_NORMAL_CHOLESKY : ceres::SPARSE_SCHUR;
    so.logging_type = ceres::SILENT;
    so.minimizer_progress_to_stdout = false;
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
    res.converged = summary.termination_type == ceres::CONVERGENCE;
    res.iterations = static_cast<int>(summary.iterations.size());
    res.initial_cost = summary.initial_cost;
    res.final_cost = summary.final_cost;
    res.message = summary.BriefReport();
    for (size_t k = 0; k < n; ++k) res.poses[k] = PoseFromParams(pose(static_cast<int>(k)));
    for (size_t k = 0; k < p.landmarks.size(); ++k)
      res.landmarks[k] = Eigen::Map<const Vec3>(&landmarks[3 * k]);
  } else {
    res.converged = true;
    res.message = "nothing to optimise";
  }
  res.seconds = clock.Seconds();
  return res;
}

}  // namespace nsl::backend
