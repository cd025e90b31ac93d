#pragma once
// Internal to the rasterizer: the per-tile compositing loops, compiled twice from one source
// (raster_kernels_impl.h): four lanes (SSE2 = the x86-64 baseline, or plain arrays elsewhere)
// and eight lanes (AVX2, with target flags), picked at run time. Every pixel sees the same
// arithmetic in both, so the forward images agree bit for bit; backward sums are added in a
// lane-count dependent order (agreement to float rounding).

#include <cstddef>
#include <cstdint>

#include "nslslam/gsmap/rasterizer.h"

namespace nsl::gsmap::kernels {

// Per-thread tile buffers: rows of `stride` floats (stride >= tile_size + lanes - 1, so a lane
// step may start at any column of the tile), tile_size rows each.
constexpr int kForwardFloatBuffers = 7;   // T, C (3), D, A, done
constexpr int kBackwardFloatBuffers = 7;  // T, the dot product behind, dL/dC/D/A (5)

inline int TileStride(int tile_size, int lanes) {
  return (tile_size + lanes - 1) / lanes * lanes + lanes;
}

struct TileArgs {
  int bx = 0, by = 0, ex = 0, ey = 0;  // tile pixels [bx, ex) x [by, ey)
  int tile_size = 0, stride = 0;
  int image_width = 0;
  const int32_t* ids = nullptr;     // the tile's list, by (depth, id)
  const uint32_t* pairs = nullptr;  // global pair index of each entry (backward)
  uint32_t count = 0;
  const Projected* projected = nullptr;
  const float* limit = nullptr;   // per Gaussian (see Rasterizer::limit_)
  const float* colors = nullptr;  // 3 per Gaussian
  float max_alpha = 0, min_alpha = 0, min_transmittance = 0;
};

struct ForwardOut {        // row-major images of image_width columns
  float* color = nullptr;  // 3 per pixel
  float* depth = nullptr;
  float* alpha = nullptr;
  float* final_t = nullptr;
  int32_t* n_processed = nullptr;
};

struct BackwardIn {
  const float* d_color = nullptr;  // 3 per pixel; nullptr = zero
  const float* d_depth = nullptr;
  const float* d_alpha = nullptr;
  const float* final_t = nullptr;
  const int32_t* n_processed = nullptr;
  float* pair_grad2d = nullptr;  // 10 per pair, in rasterizer.cc's G2 order
};

struct Scratch {
  float* f = nullptr;        // k * stride * tile_size floats (k: the buffers above)
  int32_t* i = nullptr;      // stride * tile_size
  uint64_t* rows = nullptr;  // tile_size
};

// The projection's camera: cam_from_world rotation (row-major) and translation, intrinsics and
// the guard band limits of x/z and y/z.
struct CameraArgs {
  float W[9] = {}, t[3] = {};
  float fx = 0, fy = 0, cx = 0, cy = 0, lim_x = 0, lim_y = 0;
};

struct GaussianArrays {                   // GaussianParams' arrays as floats
  const float* means = nullptr;           // 3 per Gaussian
  const float* log_scales = nullptr;      // 3
  const float* rotations = nullptr;       // 4 (w, x, y, z)
  const float* opacity_logits = nullptr;  // 1
};

constexpr int kMaxLanes = 8;

struct Kernels {
  const char* name;
  int lanes;
  // Composites one tile front to back; returns the Gaussian-pixel evaluations.
  uint64_t (*forward_tile)(const TileArgs& a, const ForwardOut& out, const Scratch& s);
  // Back to front over one tile: the screen-space gradient sums of every list entry.
  void (*backward_tile)(const TileArgs& a, const BackwardIn& in, const Scratch& s);
  // Projects the Gaussians idx[0 .. lanes): out[f * lanes + j] for the fields f = camera z, u,
  // v, 2D covariance A, B, C, its determinant, the radius, 1 / determinant, opacity.
  void (*project)(const CameraArgs& c, const GaussianArrays& g, const size_t* idx, float dilation,
                  float radius_sigmas, float* out);
  // Through the projection of the Gaussians idx[0 .. lanes): g2[k * lanes + j] their
  // screen-space gradient sums (10, rasterizer.cc's order), conic[f * lanes + j] their conics
  // (a, b, c); out[k * lanes + j] the gradients of the mean (3), log scales (3), rotation (4).
  void (*project_backward)(const CameraArgs& c, const GaussianArrays& g, const size_t* idx,
                           const float* g2, const float* conic, float* out);
};

const Kernels& Sse2Kernels();  // four lanes (plain arrays on non-x86 builds)
const Kernels* Avx2Kernels();  // nullptr when the compiler could not build them

}  // namespace nsl::gsmap::kernels
