#include "nslslam/gsmap/adam.h"

#include <cmath>
#include <utility>

#include "nslslam/core/error.h"

namespace nsl::gsmap {
namespace {
constexpr int kPer = 14;
}

void LearningRates::Validate() const {
  const std::pair<const char*, double> rates[] = {{"position", position},
                                                  {"appearance", appearance},
                                                  {"opacity", opacity},
                                                  {"scale", scale},
                                                  {"rotation", rotation}};
  for (const auto& [name, v] : rates) {
    Require(std::isfinite(v) && v >= 0 && v < 10, name, " must be in [0, 10), got ", v);
  }
}

Adam::Adam(double beta1, double beta2, double eps) : beta1_(beta1), beta2_(beta2), eps_(eps) {
  Require(beta1 >= 0 && beta1 < 1 && beta2 >= 0 && beta2 < 1 && eps > 0, "Adam: bad betas/eps");
}

void Adam::Grow(size_t n) {
  if (n <= steps_.size()) return;
  m_.resize(n * kPer, 0.0f);
  v_.resize(n * kPer, 0.0f);
  steps_.resize(n, 0);
}

void Adam::Step(GaussianParams* p, const GaussianGrads& g, const LearningRates& lr) {
  const size_t n = p->size();
  Require(g.means.size() == n, "Adam: gradients for ", g.means.size(), " Gaussians, params for ",
          n);
  Require(steps_.size() <= n, "Adam: more moments than Gaussians (missing Compact?)");
  Grow(n);
  for (size_t i = 0; i < n; ++i) {
    const int t = ++steps_[i];
    const double c1 = 1.0 - std::pow(beta1_, t), c2 = 1.0 - std::pow(beta2_, t);
    float* m = &m_[i * kPer];
    float* v = &v_[i * kPer];
    int k = 0;
    auto update = [&](float& param, float grad, double rate) {
      m[k] = static_cast<float>(beta1_ * m[k] + (1 - beta1_) * grad);
      v[k] = static_cast<float>(beta2_ * v[k] + (1 - beta2_) * grad * grad);
      const double mh = m[k] / c1, vh = v[k] / c2;
      param -= static_cast<float>(rate * mh / (std::sqrt(vh) + eps_));
      ++k;
    };
    for (int d = 0; d < 3; ++d) update(p->means[i][d], g.means[i][d], lr.position);
    for (int d = 0; d < 3; ++d) update(p->log_scales[i][d], g.log_scales[i][d], lr.scale);
    for (int d = 0; d < 4; ++d) update(p->rotations[i][d], g.rotations[i][d], lr.rotation);
    update(p->opacity_logits[i], g.opacity_logits[i], lr.opacity);
    for (int d = 0; d < 3; ++d) update(p->colors[i][d], g.colors[i][d], lr.appearance);
  }
}

void Adam::Compact(const std::vector<bool>& keep) {
  Require(keep.size() == steps_.size(), "Adam::Compact: mask of ", keep.size(), " for ",
          steps_.size(), " Gaussians");
  size_t out = 0;
  for (size_t i = 0; i < keep.size(); ++i) {
    if (!keep[i]) continue;
    for (int k = 0; k < kPer; ++k) {
      m_[out * kPer + k] = m_[i * kPer + k];
      v_[out * kPer + k] = v_[i * kPer + k];
    }
    steps_[out] = steps_[i];
    ++out;
  }
  m_.resize(out * kPer);
  v_.resize(out * kPer);
  steps_.resize(out);
}

}  // namespace nsl::gsmap
