#pragma once
// The least-squares fit of one point set onto another (Kabsch / Horn; Umeyama 1991 with scale):
// b_from_a and s minimising sum |b_i - b_from_a * (s a_i)|^2 over the pairs. One home for it:
// the anchors' RANSAC and the ATE's se3 / sim3 alignment both call it.

#include <vector>

#include "nslslam/core/se3.h"

namespace nsl {

struct PointSetFit {
  SE3 b_from_a;
  double scale = 1.0;  // 1 unless with_scale
};

// Over the pairs listed in `subset` (all pairs when null). When the a points all coincide the
// rotation is undetermined: the result is then the identity rotation, scale 1 and the translation
// between the centroids. The caller checks sizes and finiteness; an empty set gives the identity.
PointSetFit FitPointSets(const std::vector<Vec3>& a, const std::vector<Vec3>& b,
                         const std::vector<int>* subset, bool with_scale);

}  // namespace nsl
