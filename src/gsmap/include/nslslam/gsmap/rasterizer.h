#pragma once
// CPU differentiable rasterizer of 3D Gaussians (the 3DGS image model), forward and backward.
//
// Forward, per Gaussian: p_c = R_cw mu + t_cw; 2D mean by pinhole projection; 2D covariance
// Sigma2 = J W Sigma3 W^T J^T + dilation I (J the projection Jacobian, with the 3DGS guard band
// on x/z and y/z); radius = radius_sigmas * sqrt(lambda_max). Per pixel, Gaussians whose pixel
// rectangle contains it are composited front to back in (depth, index) order with
// alpha = min(max_alpha, opacity exp(-d^T Sigma2^-1 d / 2)), skipping alpha < min_alpha and
// stopping before the transmittance would fall below min_transmittance. Outputs: colour C = sum c a
// T, depth D = sum z a T (D / A is the mean depth) and alpha A = sum a T (background black). Work
// is split into tile_size x tile_size tiles with per-tile depth-sorted lists; a Gaussian is listed
// in a tile only if some pixel of the tile inside its rectangle can reach min_alpha (an
// opacity-aware ellipse test with a rounding margin, so the lists drop no contribution), and
// within a tile each row of the rectangle is stepped only over the columns that ellipse reaches
// (a rectangle no wider than one lane step is stepped whole on the rows it reaches).
// The per-pixel loops run a row's pixels in lanes (eight with AVX2, picked at run time, else
// four), the projection as many Gaussians at once; the lane count changes no forward output.
// Backward: back to front per pixel, then through the projection to every raw parameter. Screen-
// space gradients are kept per (Gaussian, tile) list entry and summed per Gaussian in a fixed
// order, so results do not depend on the thread count.

#include <cstdint>
#include <string>
#include <vector>

#include "nslslam/core/camera.h"
#include "nslslam/core/image.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/gsmap/gaussians.h"

namespace nsl::gsmap {

namespace kernels {
struct Kernels;
struct TileArgs;
}  // namespace kernels

// The exponential of the compositing (within a few ulp of std::exp for x in [-86, 88], clamped
// outside). The rasterizer evaluates it four lanes at a time; reference implementations call this
// to match the rasterizer bit for bit.
float RasterExp(float x);

struct RasterOptions {
  int tile_size = 16;
  float near_plane = 0.05f;  // m
  float max_alpha = 0.99f;
  float min_alpha = 1.0f / 255.0f;
  float min_transmittance = 1e-4f;
  float dilation = 0.3f;  // px^2 added to the 2D covariance
  float radius_sigmas = 3.0f;
  void Validate() const;
};

struct RenderView {
  PinholeCamera camera;
  SE3 cam_from_world;
};

struct RenderOutput {
  Image<Vec3f> color;
  ImageF32 depth;  // alpha-weighted depth sum; divide by alpha for the mean depth
  ImageF32 alpha;
};

// Per-Gaussian screen-space state of the last forward pass.
struct Projected {
  bool visible = false;
  float u = 0, v = 0, z = 0;
  float conic_a = 0, conic_b = 0, conic_c = 0;
  float opacity = 0;
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // pixel rectangle [x0, x1) x [y0, y1)
};

// Which compositing kernels run by default: "avx2" (eight lanes) when the CPU has AVX2 and the
// build could compile them, else "sse2" (four lanes; "scalar" on non-x86 builds).
std::string RasterKernelName();

class Rasterizer {
 public:
  // kernel: "auto" | "avx2" | "sse2" (the four-lane set, plain arrays off x86; tests compare
  // them). The forward images do not depend on the kernel; gradients agree to float rounding.
  explicit Rasterizer(const RasterOptions& options = {}, const std::string& kernel = "auto");

  // Renders the Gaussians; keeps what Backward needs until the next Forward.
  const RenderOutput& Forward(const GaussianParams& params, const RenderView& view,
                              ThreadPool& pool);
  // Gradients of a loss with respect to every raw parameter, given the loss gradients with
  // respect to the outputs of the last Forward (same params and view). Empty images mean zero.
  void Backward(const GaussianParams& params, const RenderView& view, const Image<Vec3f>& d_color,
                const ImageF32& d_depth, const ImageF32& d_alpha, GaussianGrads* grads,
                ThreadPool& pool);

  const std::vector<Projected>& projected() const { return projected_; }
  // Gaussian-pixel evaluations of the last Forward (for throughput figures): lanes evaluated,
  // which depends on the kernel's lane count.
  uint64_t evaluations() const { return evaluations_; }
  const RasterOptions& options() const { return options_; }
  const char* kernel() const;  // the kernel set in use

 private:
  // Projects every Gaussian and lists its (tile, Gaussian) pairs per block of Gaussians.
  void Project(const GaussianParams& params, const RenderView& view, ThreadPool& pool);
  // Builds the per-tile lists sorted by (depth, id) from the pairs.
  void Bin(ThreadPool& pool);
  // Tiles by decreasing list length (a dynamic schedule that balances the threads).
  void ScheduleTiles();
  // The kernel arguments of tile t.
  kernels::TileArgs TileArgsOf(const GaussianParams& params, size_t t, int W, int H,
                               int stride) const;

  RasterOptions options_;
  const kernels::Kernels* kernels_ = nullptr;
  RenderOutput out_;
  std::vector<Projected> projected_;
  int tiles_x_ = 0, tiles_y_ = 0;
  // Pairs: Gaussians are projected in blocks; block b lists the tiles of its Gaussians in id
  // order (block_tiles_[b]); pair_begin_[i] is Gaussian i's first pair within its block, and
  // its global pairs are block_base_[b] + [pair_begin_[i], pair_begin_[i] + pair_count_[i]).
  std::vector<std::vector<uint32_t>> block_tiles_;
  std::vector<uint32_t> block_base_;
  std::vector<uint32_t> pair_begin_, pair_count_;
  // Per Gaussian: the largest d^T Conic d at which alpha can still reach min_alpha (infinite
  // when min_alpha is 0), with a rounding margin.
  std::vector<float> limit_;
  // Tile lists: tile t holds ids tile_ids_[tile_begin_[t] .. tile_begin_[t+1]) by (z, id);
  // tile_pairs_ holds the global pair index of each entry.
  std::vector<uint32_t> tile_begin_;
  std::vector<int32_t> tile_ids_;
  std::vector<uint32_t> tile_pairs_;
  std::vector<uint32_t> scratch_ids_, scratch_pairs_;
  std::vector<uint32_t> tile_order_;
  ImageF32 final_t_;                // transmittance after the last contributor, per pixel
  Image<int32_t> n_processed_;      // list entries processed per pixel (up to the last contributor)
  std::vector<float> pair_grad2d_;  // 10 screen-space gradient sums per pair
  uint64_t evaluations_ = 0;
};

}  // namespace nsl::gsmap
