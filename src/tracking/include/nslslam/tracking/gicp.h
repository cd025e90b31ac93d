#pragma once
// Frame-to-model GICP with sparse anchors on SE(3).
//
// Objective (../shared/DESIGN.md): E(T) = E_geo(T) + alpha * E_anc(T) with T = world_from_source,
//   E_geo = sum_i r_i^T M_i r_i,  r_i = T p_i - mu_i,  M_i = (C_t,i + R C_s,i R^T)^-1,
//   E_anc = sum_j c_j |T a_j - b_j|^2,
//   alpha = alpha_scale * clip(tr H_geo / tr H_anc, alpha_min, alpha_max) (or a fixed alpha),
// minimised by Gauss-Newton with Levenberg damping and LEFT-multiplied updates
// T <- Exp(delta) T, delta = [omega; upsilon] (core/se3.h). With J_i = d r_i / d delta =
// [-[T p_i]x, I] and M_i held fixed during a step, the normal equations are
//   H = sum J^T M J (+ alpha sum c J^T J),  g = sum J^T M r (+ alpha sum c J^T r),  delta = -H^-1 g
// (so E ~ E0 + 2 g^T delta + delta^T H delta). Correspondences are the nearest map Gaussian within
// the level's gate (coarse to fine), recomputed every iteration; reductions run in parallel in
// fixed blocks, so results do not depend on the thread count.

#include <memory>
#include <optional>
#include <vector>

#include "nslslam/core/map.h"
#include "nslslam/core/se3.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/tracking/cloud.h"
#include "nslslam/tracking/options.h"
#include "nslslam/tracking/voxel_index.h"

namespace nsl::tracking {

// A 3D-3D anchor: a in the source (camera) frame, b in the world, confidence c in (0, 1].
// A 3D-3D anchor: a in the current camera frame, b in the world, confidence c. With has_info
// the residual T a - b is weighted by c * info (world frame; the depth-noise model of
// AnchorOptions::depth_noise_px), else by c * I (the paper's isotropic term).
struct Anchor {
  Vec3 a, b;
  double c = 1.0;
  bool has_info = false;
  Mat3 info = Mat3::Identity();
};

// A point cloud as a snapshot (version 1) of Gaussians at its points with its covariances: a
// target for aligning one cloud to another.
std::shared_ptr<const MapSnapshot> CloudSnapshot(const PreparedCloud& cloud);

// A snapshot prepared for correspondence search: one voxel index per gate (cell = gate, so a
// query visits at most 8 cells), and each Gaussian's kLocalNeighbors nearest other Gaussians (a
// hint close to the query settles its search from that list alone; see Nearest).
class PreparedTarget {
 public:
  static constexpr int kLocalNeighbors = 6;  // 6 and 8 took the fewest instructions of 6..20
  static constexpr int kWalkSteps = 8;       // hint-to-neighbour moves before a seeded search
  // `pool` (optional) parallelises the neighbour lists.
  PreparedTarget(std::shared_ptr<const MapSnapshot> snapshot, const std::vector<double>& gates,
                 ThreadPool* pool = nullptr);
  uint64_t version() const { return snapshot_->version; }
  const GaussianSet& gaussians() const { return snapshot_->gaussians; }
  const MapSnapshot& snapshot() const { return *snapshot_; }
  // The index whose cell equals `gate` (built in the constructor); throws if none was built.
  const VoxelHashIndex& IndexFor(double gate) const;
  // The nearest Gaussian within `gate` (one of the constructor's gates; throws otherwise), exactly
  // as IndexFor(gate).Nearest(q, gate), but searched from the finest index up: a neighbour found
  // within a smaller gate is already the nearest within any larger one, and a fine cell holds
  // far fewer points than a coarse one.
  Neighbor Nearest(const Vec3f& q, double gate) const { return Nearest(q, gate, -1); }
  // The same result, given a hint (a Gaussian index, e.g. the previous iteration's
  // correspondence; -1 = none): when the hint lies within `gate`, the finest index whose gate
  // holds it is searched from it (see VoxelHashIndex::NearestFrom), visiting a few cells only.
  // When q lies within half the distance from the hint to the last of its listed neighbours,
  // every unlisted Gaussian is farther from q than the hint, so the nearest is the best of the
  // hint and its list (the same answer, bit for bit) and no cell is visited.
  Neighbor Nearest(const Vec3f& q, double gate, int hint) const;

 private:
  std::shared_ptr<const MapSnapshot> snapshot_;
  std::vector<double> gates_;
  std::vector<VoxelHashIndex> indices_;
  std::vector<size_t> ascending_;  // indices_ by ascending gate
  // Gaussian j's kLocalNeighbors nearest others at local_[j * kLocalNeighbors ..] (padded with j
  // itself when fewer lie within the list index's near radius), and local_r2_[j]: a squared
  // radius around its mean (a little under a quarter of the squared distance to the farthest
  // listed one, or to the near radius with fewer listed) within which no unlisted Gaussian can be
  // nearer than j.
  std::vector<int> local_;
  std::vector<float> local_r2_;
};

// Normal equations of one term at a pose.
struct LinearSystem {
  Mat6 H = Mat6::Zero();
  Vec6 g = Vec6::Zero();
  double error = 0.0;  // E at the pose
  int count = 0;       // correspondences / anchors used
};

// One GICP correspondence (source i <-> target j) with M = (C_t + R C_s R^T)^-1.
struct Correspondence {
  int source = -1, target = -1;
};

// The GICP residual r = T p - mu and its Jacobian d r / d delta for T <- Exp(delta) T.
Vec3 GicpResidual(const SE3& T, const Vec3& p, const Vec3& mu, Mat36* jacobian);
// E_geo over fixed correspondences with weights M evaluated at `weights_at` (pass T itself for
// the usual linearisation; a fixed pose makes E a function of T alone, for derivative checks).
LinearSystem LinearizeGeo(const PreparedCloud& source, const GaussianSet& target,
                          const std::vector<Correspondence>& pairs, const SE3& T,
                          const SE3& weights_at);
// When the anchors' keypoints were exposed at another instant than the depth (a colour camera
// `offset` seconds late), where that exposure was depends on the pose being solved: at pose T it
// is T * Exp(gain * log(reference^-1 T)) with gain = offset / frame interval (the frame's own
// motion since the previous one, carried over the offset). The anchors' points were placed with a
// guess of that motion (rgb_from_depth inverts it); solving with the motion tied to T removes the
// guess's error from the pose, where a fixed guess feeds it back through the motion model.
struct AnchorExposure {
  SE3 world_from_reference;  // the previous frame's pose
  double gain = 0;
  SE3 rgb_from_depth;  // the inverse of the depth_from_rgb the anchors' points were placed with
  // Where the keypoints were seen, for the camera at `world_from_cam` (as world_from_cam).
  SE3 ExposureAt(const SE3& world_from_cam) const;
  // How much faster the moved points follow T than fixed ones (first order).
  double JacobianScale() const { return 1.0 + gain; }
};
// The anchors' system at T. With an exposure, each point is moved to the exposure at T and the
// Jacobian is the first-order one of the moved point, (1 + gain) times the fixed point's.
LinearSystem LinearizeAnchors(const std::vector<Anchor>& anchors, const SE3& T,
                              const AnchorExposure* exposure = nullptr);
// alpha = clip(tr H_geo / tr H_anc, lo, hi); lo when tr H_anc is 0.
double AdaptiveAlpha(const Mat6& H_geo, const Mat6& H_anc, double lo, double hi);

struct GicpResult {
  SE3 world_from_source;
  bool converged = false;  // the last level's update fell below the eps thresholds
  int iterations = 0;      // over all levels
  // The statistics below are measured at the fine gate at the final pose or, when the last level
  // converged, at its last linearisation (within rotation_eps / translation_eps of it).
  int correspondences = 0;
  double inlier_ratio = 0;  // correspondences / source points
  double fitness_rms = 0;   // RMS distance |T p - mu| over those correspondences (m)
  double mahalanobis = 0;   // E_geo / correspondences at the final pose
  double alpha = 0;         // last anchor weight used (0 without anchors)
  int anchors_used = 0;
  int degenerate_directions = 0;  // of the last step's H (see GicpOptions::degeneracy_ratio)
  Mat6 hessian = Mat6::Zero();    // H_geo at the final pose (fine gate)
  // Weakest over largest eigenvalue of that H_geo in the degeneracy test's scaled frame: near 0
  // where depth alone leaves a direction unobserved (a lone plane, a wall and a floor).
  double geo_weakest_ratio = 0;
};

struct AlignOptions {
  std::vector<double> gates;  // coarse to fine; the last one measures inliers
  bool use_anchors = false;
  double fixed_alpha = 0.0;  // > 0: use it
  double alpha_min = 1e-3, alpha_max = 1e3;
  double alpha_scale = 1.0;  // on the adaptive alpha (AnchorOptions::alpha_scale says why)
  std::optional<AnchorExposure> exposure;  // the anchors' keypoints seen at another instant
};

// Aligns the source (camera frame) to the target from `initial` (world_from_source).
GicpResult AlignGicp(const PreparedCloud& source, const PreparedTarget& target,
                     const std::vector<Anchor>& anchors, const SE3& initial,
                     const GicpOptions& gicp, const AlignOptions& align, ThreadPool* pool);

// Correspondences at a pose and gate (what every iteration uses), for tests and diagnostics.
std::vector<Correspondence> FindCorrespondences(const PreparedCloud& source,
                                                const PreparedTarget& target, const SE3& T,
                                                double gate, ThreadPool* pool);

}  // namespace nsl::tracking
