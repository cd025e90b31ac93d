#pragma once
// Median depth of a rendered view: per pixel, the depth of the Gaussian at which the front-to-back
// transmittance first falls below one half (0 where it never does). Unlike the mean depth D / A
// of the compositing it does not blend a foreground edge into the background behind it, so it is
// the depth the map reports (evaluation, `nslslam render`); it is not differentiable, and the
// optimisation keeps using the mean depth.

#include <vector>

#include "nslslam/core/image.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/gsmap/rasterizer.h"

namespace nsl::gsmap {

// From the projection of a Rasterizer::Forward pass (Rasterizer::projected()) for an image of
// width x height, with the same compositing rules (alpha cut-offs, transmittance stop, order by
// depth then index) as that pass.
ImageF32 MedianDepth(const std::vector<Projected>& projected, int width, int height,
                     const RasterOptions& options, ThreadPool& pool);

}  // namespace nsl::gsmap
