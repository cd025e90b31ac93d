#include "nslslam/core/point_fit.h"

#include <Eigen/SVD>

namespace nsl {

PointSetFit FitPointSets(const std::vector<Vec3>& a, const std::vector<Vec3>& b,
                         const std::vector<int>* subset, bool with_scale) {
  const size_t n = subset != nullptr ? subset->size() : a.size();
  PointSetFit out;
  if (n == 0) return out;
  auto at = [&](size_t k) { return subset != nullptr ? static_cast<size_t>((*subset)[k]) : k; };
  Vec3 ca = Vec3::Zero(), cb = Vec3::Zero();
  for (size_t k = 0; k < n; ++k) {
    ca += a[at(k)];
    cb += b[at(k)];
  }
  ca /= static_cast<double>(n);
  cb /= static_cast<double>(n);
  Mat3 S = Mat3::Zero();
  double spread = 0;  // sum |a_i - ca|^2
  for (size_t k = 0; k < n; ++k) {
    const Vec3 da = a[at(k)] - ca;
    S += (b[at(k)] - cb) * da.transpose();
    spread += da.squaredNorm();
  }
  if (spread <= 1e-24 * static_cast<double>(n) * (1.0 + ca.squaredNorm())) {
    out.b_from_a = SE3(Mat3::Identity(), cb - ca);
    return out;
  }
  Eigen::JacobiSVD<Mat3> svd(S, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Vec3 d(1, 1, 1);
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) d(2) = -1;
  const Mat3 R = svd.matrixU() * d.asDiagonal() * svd.matrixV().transpose();
  out.scale = with_scale ? svd.singularValues().dot(d) / spread : 1.0;
  out.b_from_a = SE3(so3::Orthonormalize(R), cb - out.scale * (R * ca));
  return out;
}

}  // namespace nsl
