#pragma once
// Windowed bundle adjustment and pose-graph optimisation (the paper's Eq. (ba)), solved with
// Ceres behind this header: keyframe poses (world_from_cam) and world landmarks, tied by robust
// reprojection factors, range factors from depth |T_i^-1 L_j| - r_ij, and relative-pose factors
// (front-end odometry, loop closures) weighted by their square-root information. A problem
// without landmarks is a pose graph. Keyframes marked fixed hold still (the window's older
// keyframes, the gauge).

#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "nslslam/core/camera.h"
#include "nslslam/core/enum_names.h"
#include "nslslam/core/se3.h"

namespace nsl::backend {

enum class RobustLoss { kHuber, kCauchy };

struct BaObservation {
  int keyframe = -1, landmark = -1;
  Vec2 pixel = Vec2::Zero();
  // The keypoint's localisation noise in units of BaOptions::pixel_sigma (its pyramid scale: a
  // keypoint found at a coarser level is located that much less precisely).
  double pixel_scale = 1.0;
  // The camera that took the pixel relative to the keyframe's pose (the colour exposure relative
  // to the depth instant, world_from_cam's time); identity when they coincide.
  SE3 rgb_from_cam;
  double range = NAN;  // m from the keyframe's camera centre (depth); NaN = none
};

// A relative pose between two keyframes, measured i_from_j = T_i^-1 T_j.
struct BaRelativePose {
  int i = -1, j = -1;
  SE3 i_from_j;
  Mat6 sqrt_information = Mat6::Identity();  // [omega; upsilon] ordering
};

struct BaProblem {
  PinholeCamera camera;
  std::vector<SE3> poses;       // world_from_cam per keyframe: the initial values
  std::vector<bool> fixed;      // per keyframe (empty: none fixed)
  std::vector<Vec3> landmarks;  // world
  std::vector<BaObservation> observations;
  std::vector<BaRelativePose> relative_poses;
};

struct BaOptions {
  int max_iterations = 20;
  RobustLoss loss = RobustLoss::kHuber;
  double pixel_sigma = 1.0;  // px, the keypoints' localisation noise
  double loss_scale = 2.0;   // in sigmas: where the robust loss starts to down-weight
  // Range noise of depth: sigma(r) = range_sigma_1m * r^2 (structured light's error grows with
  // the square of the distance).
  double range_sigma_1m = 0.005;
  double function_tolerance = 1e-6;
  int threads = 1;

  void Validate() const;
};

struct BaResult {
  bool converged = false;  // the solver met a tolerance (not the iteration limit or a failure)
  int iterations = 0;
  double initial_cost = 0, final_cost = 0;
  double seconds = 0;
  std::vector<SE3> poses;
  std::vector<Vec3> landmarks;
  std::string message;  // the solver's report line
};

// Throws nsl::Error for an inconsistent problem (indices out of range, sizes that differ,
// non-finite values) or bad options.
BaResult SolveBundleAdjustment(const BaProblem& problem, const BaOptions& options);

}  // namespace nsl::backend

namespace nsl {
template <>
struct EnumNames<backend::RobustLoss> {
  static constexpr std::pair<backend::RobustLoss, const char*> kNames[] = {
      {backend::RobustLoss::kHuber, "huber"}, {backend::RobustLoss::kCauchy, "cauchy"}};
};
}  // namespace nsl
