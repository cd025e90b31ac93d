#pragma once
// Median depth of a rendered view: per pixel, the depth of the Gaussian at which the front-to-back
// transmittance first falls below one half (0 where it never does). Unlike the mean depth D / A
// of the compositing it does not blend a foreground edge into the background behind it, so it is
// the depth the map reports (evaluation, `nslslam render`); it is not differentiable, and the
// optimisation keeps using the mean depth.
//
// Which depth of that Gaussian a pixel reports:
// - kCentre: the depth of its mean, the same for every pixel it covers (what the compositing
//   blends). On a slanted surface a flat Gaussian's footprint spans a range of depths, so pixels
//   off its centre are off the surface by up to ~3 sigma x tan(slant).
// - kRaySurface: the depth along the pixel's ray of the Gaussian's densest point,
//   t* = (r^T S^-1 mu) / (r^T S^-1 r) for the ray r = ((x - cx) / fx, (y - cy) / fy, 1), S the
//   camera-frame covariance and mu the camera-frame mean; for a flat Gaussian this is where the
//   ray meets its plane. Clamped to the centre depth +- 3 x its largest standard deviation (rays
//   almost parallel to the plane).

#include <vector>

#include "nslslam/core/image.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/gsmap/gaussians.h"
#include "nslslam/gsmap/rasterizer.h"

namespace nsl::gsmap {

enum class MedianDepthAt { kCentre, kRaySurface };

// From the projection of a Rasterizer::Forward pass (Rasterizer::projected()) for an image of
// width x height, with the same compositing rules (alpha cut-offs, transmittance stop, order by
// depth then index) as that pass. Reports the centre depth (MedianDepthAt::kCentre).
ImageF32 MedianDepth(const std::vector<Projected>& projected, int width, int height,
                     const RasterOptions& options, ThreadPool& pool);
// The same pixels decided, reporting `at`; params and view must be those of the Forward pass.
ImageF32 MedianDepth(const GaussianParams& params, const RenderView& view,
                     const std::vector<Projected>& projected, const RasterOptions& options,
                     ThreadPool& pool, MedianDepthAt at = MedianDepthAt::kRaySurface);

// Depth of the strongest surface along each pixel's ray. The compositing's contributions (weight
// T alpha, ray-surface depth as above) are grouped front to back into surfaces: a contribution
// joins the current surface when its depth is within `tolerance` x depth of the surface's weighted
// mean depth, else it starts a new one. The surface with the largest summed weight reports its
// weighted mean depth, where that weight is at least min_weight (else 0). Unlike the median, the
// faint tails of a foreground edge (each below half the pixel's weight) do not hide the background
// behind them, and the layers of one surface (Gaussians seeded by different keyframes) are
// averaged instead of taking the one where the transmittance happens to cross one half.
// The map's tolerance is MapOptions::surface_tolerance.
ImageF32 SurfaceDepth(const GaussianParams& params, const RenderView& view,
                      const std::vector<Projected>& projected, const RasterOptions& options,
                      ThreadPool& pool, float tolerance, float min_weight = 0.3f);

}  // namespace nsl::gsmap
