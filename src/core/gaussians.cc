#include "nslslam/core/gaussians.h"

#include <algorithm>

#include "nslslam/core/error.h"

namespace nsl {
namespace {

template <typename T>
void RequireSize(const std::vector<T>& v, size_t n, const char* name) {
  Require(v.empty() || v.size() == n, "gaussians: ", name, " has ", v.size(), " entries, means ",
          n);
}

template <typename T>
void AppendTo(std::vector<T>& to, const std::vector<T>& from) {
  to.insert(to.end(), from.begin(), from.end());
}

}  // namespace

void GaussianSet::Validate() const {
  const size_t n = means.size();
  Require(covariances.size() == n, "gaussians: covariances has ", covariances.size(),
          " entries, means ", n);
  RequireSize(normals, n, "normals");
  RequireSize(colors, n, "colors");
  RequireSize(scales, n, "scales");
  RequireSize(rotations, n, "rotations");
  RequireSize(opacities, n, "opacities");
  for (size_t i = 0; i < n; ++i)
    Require(means[i].allFinite(), "gaussians: mean ", i, " is not finite");
}

void GaussianSet::Transform(const SE3& new_from_old) {
  const Eigen::Matrix3f R = new_from_old.Rotation().cast<float>();
  const Eigen::Vector3f t = new_from_old.Translation().cast<float>();
  const Eigen::Quaternionf q(R);
  for (Eigen::Vector3f& m : means) m = R * m + t;
  for (Eigen::Matrix3f& c : covariances) c = R * c * R.transpose();
  for (Eigen::Vector3f& n : normals) n = R * n;
  for (Eigen::Quaternionf& r : rotations) r = q * r;
}

void GaussianSet::Append(const GaussianSet& o) {
  AppendTo(means, o.means);
  AppendTo(covariances, o.covariances);
  AppendTo(normals, o.normals);
  AppendTo(colors, o.colors);
  AppendTo(scales, o.scales);
  AppendTo(rotations, o.rotations);
  AppendTo(opacities, o.opacities);
}

Eigen::Matrix3f ClampedCovariance(const Eigen::Matrix3f& U, const Eigen::Vector3f& l,
                                  float eigen_floor) {
  Eigen::Vector3f e;
  if (!(l(1) > 1e-12f * std::max(1.0f, l(2))) || !l.allFinite()) return Eigen::Matrix3f::Identity();
  for (int i = 0; i < 3; ++i) e(i) = std::clamp(l(i) / l(1), eigen_floor, 1.0f);
  return U * e.asDiagonal() * U.transpose();
}

Eigen::Matrix3f NormalizedCovarianceFromScales(const Eigen::Quaternionf& rotation,
                                               const Eigen::Vector3f& scales, float eigen_floor) {
  // Sort the axes by scale so that "middle" is well defined.
  const Eigen::Matrix3f R = rotation.normalized().toRotationMatrix();
  int idx[3] = {0, 1, 2};
  std::sort(idx, idx + 3, [&](int a, int b) { return std::abs(scales(a)) < std::abs(scales(b)); });
  Eigen::Matrix3f U;
  Eigen::Vector3f l;
  for (int i = 0; i < 3; ++i) {
    U.col(i) = R.col(idx[i]);
    l(i) = scales(idx[i]) * scales(idx[i]);
  }
  return ClampedCovariance(U, l, eigen_floor);
}

}  // namespace nsl
