#pragma once
// Internal: the SGM inner loops, compiled four times (scalar, SSE2 = the x86-64 baseline, AVX2 and
// AVX-512 with target flags) from one source (sgm_kernels_impl.h) and picked at run time. All
// give bit-identical integers.

#include <cstddef>
#include <cstdint>

namespace nsl::depth::kernels {

struct Params {
  int width = 0, height = 0;
  int count = 0;  // disparities (multiple of 32)
  int dmin = 0;
  int bits = 0;          // census bits = the largest cost, also the cost of an outside pixel
  int planes = 0;        // ceil(bits / 8): byte planes of the right census
  int plane_stride = 0;  // bytes per plane row (>= width + dmin + count + 32)
  int p1 = 0, p2 = 0;
  bool eight_paths = true;
};

// Per-pass scratch (allocated by the matcher, 64-byte aligned, with 64 bytes of readable slack
// before and after every buffer). v, d_back, d_ahead and the minima have a guard pixel at x = -1
// and x = width that stays zero (the kernels never write it).
struct PassBuffers {
  uint8_t* cost = nullptr;                  // width * count (the matcher points it at the row)
  uint8_t* v[2] = {nullptr, nullptr};       // vertical path, previous/current row: width * count
  uint8_t* d_back[2] = {nullptr, nullptr};  // diagonal from x - xstep of the previous row
  uint8_t* d_ahead = nullptr;               // diagonal from x + xstep (updated in place)
  uint8_t* vmin[2] = {nullptr, nullptr};
  uint8_t* dbmin[2] = {nullptr, nullptr};
  uint8_t* damin = nullptr;  // width each
  uint16_t* sum = nullptr;   // width * count: the sum of this pass's paths
};

// One row of a pass_pair call: its census planes, costs (computed into it when compute_cost),
// sums and the other pass's sums to add (null for none; the same for both rows).
struct PairRow {
  const uint8_t* left_planes = nullptr;
  const uint8_t* right_planes = nullptr;
  uint8_t* cost = nullptr;
  uint16_t* sum = nullptr;
  const uint16_t* add_from = nullptr;
};

struct WtaParams {
  int width = 0, count = 0, dmin = 0;
  double uniqueness = 0;
  int lr_max_diff = 1;
  bool subpixel = true;
};

// The intensity refinement (sgm_refine_impl.h): images as floats in padded rows of `stride`
// floats with at least 32 zero floats before and after each row's `width` pixels.
// The matcher fills it from SgmOptions (the defaults live there).
struct RefineParams {
  int width = 0, height = 0, stride = 0;
  int rx = 0, ry = 0;  // window (2 rx + 1) x (2 ry + 1), 2 rx + 1 <= 16
  int passes = 0;
  double min_fit = 0;  // R^2 below this fails the fit
  // A failed fit in a flat window (RMS residual below max_residual) keeps the plain disparity
  // where the wide window around it ((2 wide_rx + 1) x (2 wide_ry + 1), 2 wide_rx + 1 <= 16) has
  // a variance of at least wide_min_variance and fits at the plain disparity with R^2 >= min_fit.
  double max_residual = 0;
  int wide_rx = 0, wide_ry = 0;
  double wide_min_variance = 0;
};

// The plane smoothing (sgm_smooth_impl.h) of the disparities: a copy of them in padded rows of
// `stride` floats with at least radius + 16 zero floats before and after each row's `width`
// pixels. The matcher fills it from SgmOptions (the defaults live there).
struct SmoothParams {
  int width = 0, height = 0, stride = 0;
  int radius = 0, step = 1;  // samples every `step` px in a (2 radius + 1)^2 window; step | radius
  float max_diff = 0;        // inliers: valid and within this of the centre (px)
  int min_count = 0;         // inliers the plane needs
};

// What RefineRow did besides refining.
struct RefineCounts {
  int rejected = 0;  // failed fits made invalid
  int kept = 0;      // failed fits that kept the plain disparity
};

struct Kernels {
  const char* name;
  // Census of one row as nibble planes: `row` points at pixel (0, y) of a border-replicated
  // padded image; bit i of the code = row[x + off_a[i]] < row[x + off_b[i]]; byte b of the code
  // (bits 8b..8b+7) goes to plane 2b (low nibble) and 2b + 1 (high nibble), times 4 if times4.
  void (*census_row)(const uint8_t* row, int width, const int* off_a, const int* off_b, int bits,
                     bool times4, uint8_t* planes, size_t plane_stride);
  // Costs of one row (cost[x * count + k]) from the census codes as nibble planes: byte plane b
  // of a code splits into nibble planes 2b (low) and 2b + 1 (high), plane i at i * plane_stride.
  // right: reversed (entry j = width - 1 - x), the nibble itself; left: 4 * the nibble, and
  // left == right_planes + 2 * planes * plane_stride (one buffer).
  void (*cost_row)(const Params& p, const uint8_t* left_planes, const uint8_t* right_planes,
                   uint8_t* cost);
  // Costs of one row into bufs.cost (when compute_cost; else bufs.cost holds them), then one row
  // of the pass (xstep = +1: left to right, paths
  // from the left / top; -1: right to left, from the right / bottom) into bufs.sum, plus
  // add_from when not null. first_row: the pass starts here; parity alternates double buffers.
  void (*pass_row)(const Params& p, const uint8_t* left_planes, const uint8_t* right_planes,
                   bool compute_cost, int xstep, bool first_row, int parity,
                   const uint16_t* add_from, PassBuffers& bufs);
  // Winner-take-all on one row of aggregated costs (sum is only read): disparity
  // (px, 0 = invalid), confidence, raw integer disparity (dmin + k). scratch: 4 * width + 3 * count
  // + 64.
  void (*wta_row)(const WtaParams& p, uint16_t* sum, uint16_t* scratch, float* disparity,
                  float* confidence, int16_t* raw);
  // pass_row on two consecutive rows of a pass at once (rows[0] with parity, then rows[1], the
  // next row in the pass's direction, with parity ^ 1; neither is the pass's first row), the
  // same results; bufs.cost and bufs.sum are not used. Interleaving the two rows (where the
  // registers hold both) hides the latency of the horizontal path.
  void (*pass_pair)(const Params& p, bool compute_cost, int xstep, int parity,
                    const PairRow rows[2], PassBuffers& bufs);
  // Refines the valid disparities of row y (ry <= y < height - ry) in place; where the fit
  // fails, keeps the plain disparity (a flat window that the wide window explains) or
  // invalidates (0) the pixel. Returns the counts. left / right point at pixel (0, 0) of the
  // padded float images.
  RefineCounts (*refine_row)(const RefineParams& p, const float* left, const float* right, int y,
                             float* disparity, float* confidence);
  // Smooths the valid disparities of row y: `in` points at pixel (0, 0) of the padded copy of
  // the disparities, `out` at row y of the result (only its smoothed pixels are written).
  void (*smooth_row)(const SmoothParams& p, const float* in, int y, float* out);
};

const Kernels& ScalarKernels();
const Kernels& Sse2Kernels();    // == scalar on non-x86 builds
const Kernels* Avx2Kernels();    // nullptr when the compiler could not build them
const Kernels* Avx512Kernels();  // the same; falls back to Avx2Kernels() for some shapes

}  // namespace nsl::depth::kernels
