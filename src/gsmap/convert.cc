#include "nslslam/gsmap/convert.h"

#include <algorithm>
#include <cmath>

#include "nslslam/core/error.h"

namespace nsl::gsmap {

io::GaussianCloud ToGaussianCloud(const GaussianParams& p) {
  io::GaussianCloud c;
  const size_t n = p.size();
  c.positions = p.means;
  c.log_scales = p.log_scales;
  c.rotations = p.rotations;
  c.opacity_logits = p.opacity_logits;
  c.f_dc.resize(n);
  for (size_t i = 0; i < n; ++i) c.f_dc[i] = io::RgbToShDc(p.colors[i]);
  return c;
}

GaussianParams FromGaussianCloud(const io::GaussianCloud& c) {
  GaussianParams p;
  for (size_t i = 0; i < c.size(); ++i) {
    p.Append(c.positions[i], c.log_scales[i], c.rotations[i], c.opacity_logits[i],
             io::ShDcToRgb(c.f_dc[i]));
  }
  p.Validate();
  return p;
}

GaussianSet ToGaussianSet(const GaussianParams& p, float eigen_floor,
                          const std::vector<char>* select) {
  GaussianSet out;
  for (size_t i = 0; i < p.size(); ++i) {
    if (select != nullptr && !(*select)[i]) continue;
    const Vec4f& q = p.rotations[i];
    const Eigen::Quaternionf rot = Eigen::Quaternionf(q[0], q[1], q[2], q[3]).normalized();
    const Vec3f scales = p.log_scales[i].array().exp();
    out.means.push_back(p.means[i]);
    out.covariances.push_back(NormalizedCovarianceFromScales(rot, scales, eigen_floor));
    out.colors.push_back(p.colors[i]);
    out.scales.push_back(scales);
    out.rotations.push_back(rot);
    out.opacities.push_back(Sigmoid(p.opacity_logits[i]));
  }
  return out;
}

io::GaussianCloud ToGaussianCloud(const GaussianSet& g) {
  g.Validate();
  io::GaussianCloud out;
  const size_t n = g.size();
  out.positions = g.means;
  out.normals = g.normals;
  out.f_dc.resize(n);
  out.opacity_logits.resize(n);
  out.log_scales.resize(n);
  out.rotations.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3f rgb = g.colors.empty() ? Eigen::Vector3f::Constant(0.5f) : g.colors[i];
    out.f_dc[i] = io::RgbToShDc(rgb);
    const float o = g.opacities.empty() ? 0.9f : std::clamp(g.opacities[i], 1e-4f, 1 - 1e-4f);
    out.opacity_logits[i] = Logit(o);
    const Eigen::Vector3f s = g.scales.empty() ? Eigen::Vector3f::Constant(0.01f) : g.scales[i];
    for (int a = 0; a < 3; ++a) out.log_scales[i](a) = std::log(std::max(s(a), 1e-4f));
    const Eigen::Quaternionf q =
        g.rotations.empty() ? Eigen::Quaternionf::Identity() : g.rotations[i].normalized();
    out.rotations[i] = Eigen::Vector4f(q.w(), q.x(), q.y(), q.z());
  }
  return out;
}

}  // namespace nsl::gsmap
