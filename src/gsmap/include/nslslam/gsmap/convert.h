#pragma once
// Every conversion between the three Gaussian layouts, in one place:
// - nsl::GaussianSet (core/gaussians.h): the exchange type, activated values;
// - GaussianParams (gaussians.h): the optimiser's raw parameters;
// - io::GaussianCloud (io/ply.h): the 3DGS PLY record.
// Params and the PLY record share means, log-scales, (w, x, y, z) rotations and opacity logits;
// colour <-> SH degree 0 (f_dc = (rgb - 0.5) / C0). Higher SH bands are not used by the map and
// are dropped on import.

#include <vector>

#include "nslslam/core/gaussians.h"
#include "nslslam/gsmap/gaussians.h"
#include "nslslam/io/ply.h"

namespace nsl::gsmap {

io::GaussianCloud ToGaussianCloud(const GaussianParams& params);
// Throws nsl::Error for non-finite values (naming the Gaussian).
GaussianParams FromGaussianCloud(const io::GaussianCloud& cloud);

// The Gaussians with a non-zero entry in `select` (or all), activated, with covariances
// normalised as tracking expects (NormalizedCovarianceFromScales with eigen_floor).
GaussianSet ToGaussianSet(const GaussianParams& params, float eigen_floor,
                          const std::vector<char>* select = nullptr);

// The exchange type in the 3DGS PLY layout (normals kept; absent colours are grey, absent
// opacities 0.9, absent scales 1 cm; opacities clamped to [1e-4, 1 - 1e-4] and scales to >= 1e-4
// so that logits and logs stay finite).
io::GaussianCloud ToGaussianCloud(const GaussianSet& gaussians);

}  // namespace nsl::gsmap
