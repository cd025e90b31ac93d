#pragma once
// The one Gaussian exchange type: what a map hands to tracking, what the pipeline exports and
// what PLY files are written from. Values are activated (metric scales, unit quaternions,
// opacities in 0..1, linear RGB) and in the world frame.
//
// Two other layouts exist for their own reasons and convert to and from this one in one place
// (gsmap/convert.h): the optimiser's raw parameters (gsmap::GaussianParams: log scales, logits)
// and the 3DGS PLY record (io::GaussianCloud: the file's raw storage, SH coefficients).
//
// COVARIANCE NORMALISATION (what GICP registers against, as GS-ICP SLAM does): with the
// eigen-decomposition C = U diag(l0 <= l1 <= l2) U^T, the normalised covariance is
// U diag(clamp(l_i / l1, floor, 1)) U^T: scale-free, the middle axis 1, a flat patch becomes
// diag(floor, 1, 1) in its own frame (plane-to-plane GICP), and near-degenerate neighbourhoods
// (l1 ~ 0: collinear or repeated points) become the identity. The floor bounds the condition
// number of (C_t + R C_s R^T).

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <vector>

#include "nslslam/core/se3.h"

namespace nsl {

// The floor of the normalisation unless a caller sets its own (tracking.source.eigen_floor).
inline constexpr float kDefaultEigenFloor = 1e-3f;

struct GaussianSet {
  std::vector<Eigen::Vector3f> means;
  std::vector<Eigen::Matrix3f> covariances;   // normalised (above)
  std::vector<Eigen::Vector3f> normals;       // optional
  std::vector<Eigen::Vector3f> colors;        // optional, linear RGB 0..1
  std::vector<Eigen::Vector3f> scales;        // optional, metric per-axis std-dev
  std::vector<Eigen::Quaternionf> rotations;  // optional, axes of `scales`
  std::vector<float> opacities;               // optional, activated 0..1
  size_t size() const { return means.size(); }
  // Throws nsl::Error naming the array whose size is wrong or the first non-finite mean.
  void Validate() const;
  // Appends `other` (both must fill the same optional arrays).
  void Append(const GaussianSet& other);
  // Moves every Gaussian rigidly: means, covariances, normals and rotations.
  void Transform(const SE3& new_from_old);
};

// The normalisation above of eigenvectors U (columns, ascending eigenvalues) and eigenvalues l.
Eigen::Matrix3f ClampedCovariance(const Eigen::Matrix3f& U, const Eigen::Vector3f& l,
                                  float eigen_floor);
// The same normalisation of a Gaussian given by rotation R and per-axis scales s
// (covariance R diag(s^2) R^T): R diag(clamp(s_i^2 / s_mid^2, floor, 1)) R^T.
Eigen::Matrix3f NormalizedCovarianceFromScales(const Eigen::Quaternionf& rotation,
                                               const Eigen::Vector3f& scales, float eigen_floor);

inline float Sigmoid(float x) { return 1.0f / (1.0f + std::exp(-x)); }
// Inverse of Sigmoid; p must be in (0, 1) (0 and 1 give -inf and +inf).
inline float Logit(float p) { return std::log(p / (1.0f - p)); }
inline float Logit(double p) { return static_cast<float>(std::log(p / (1.0 - p))); }

}  // namespace nsl
