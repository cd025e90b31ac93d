#pragma once
// Adam over the Gaussian parameters with one learning rate per parameter group. LearningRates'
// own defaults are the paper's mapping rates (position 1.6e-6, appearance 2.5e-3, opacity 5e-2,
// scale 5e-3, rotation 1e-3); MapOptions sets the values the map uses.
// Moments follow the Gaussians when they are appended or pruned.

#include <vector>

#include "nslslam/gsmap/gaussians.h"

namespace nsl::gsmap {

struct LearningRates {
  double position = 1.6e-6;
  double appearance = 2.5e-3;
  double opacity = 5e-2;
  double scale = 5e-3;
  double rotation = 1e-3;
  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("position", position, "learning rate of the means");
    v("appearance", appearance, "learning rate of the colours");
    v("opacity", opacity, "learning rate of the opacity logits");
    v("scale", scale, "learning rate of the log-scales");
    v("rotation", rotation, "learning rate of the quaternions");
  }
};

class Adam {
 public:
  explicit Adam(double beta1 = 0.9, double beta2 = 0.999, double eps = 1e-15);
  // One step on every Gaussian; moments are created (zero) for Gaussians added since the last
  // call. Per-Gaussian step counts keep the bias correction right for late arrivals.
  void Step(GaussianParams* params, const GaussianGrads& grads, const LearningRates& lr);
  // Keeps the moments of Gaussians whose keep[i] is true, in order (call with the same mask as
  // the parameters' pruning).
  void Compact(const std::vector<bool>& keep);
  size_t size() const { return steps_.size(); }

 private:
  void Grow(size_t n);
  double beta1_, beta2_, eps_;
  // 14 values per Gaussian: mean 3, log-scale 3, rotation 4, opacity 1, colour 3.
  std::vector<float> m_, v_;
  std::vector<int> steps_;
};

}  // namespace nsl::gsmap
