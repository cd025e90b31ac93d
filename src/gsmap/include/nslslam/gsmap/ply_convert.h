#pragma once
// Conversion between the map's raw parameters and the 3DGS PLY layout (io::GaussianCloud):
// same means, log-scales, (w, x, y, z) rotations and opacity logits; colour <-> SH degree 0
// (f_dc = (rgb - 0.5) / C0). Higher SH bands are not used by the map and are dropped on import.

#include "nslslam/gsmap/gaussians.h"
#include "nslslam/io/ply.h"

namespace nsl::gsmap {

io::GaussianCloud ToGaussianCloud(const GaussianParams& params);
// Throws nsl::Error for non-finite values (naming the Gaussian).
GaussianParams FromGaussianCloud(const io::GaussianCloud& cloud);

}  // namespace nsl::gsmap
