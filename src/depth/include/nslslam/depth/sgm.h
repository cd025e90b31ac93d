#pragma once
// Semi-global matching (Hirschmueller 2008) for rectified structured-light pairs.
//
// Pipeline, all on integers up to the winner-take-all:
//   census transform (full census, or centre-symmetric census, window up to 64 bits) of both
//   images -> matching cost C(x, y, k) = popcount(census_left(x) ^ census_right(x - dmin - k)) ->
//   cost aggregation along 8 (or 4) paths with penalties P1/P2:
//     L_r(p, k) = C(p, k) + min(L_r(p-r, k), L_r(p-r, k+-1) + P1, min_j L_r(p-r, j) + P2)
//                 - min_j L_r(p-r, j),   L_r = C at the first pixel of a path,
//   S(p, k) = sum_r L_r(p, k) -> winner-take-all (lowest k on ties) -> uniqueness ratio,
//   left-right consistency check, sub-pixel parabola, speckle removal, then (on floats) the
//   intensity refinement of the sub-pixel disparity, which also invalidates the pixels whose
//   window it cannot explain (a flat window between dots that a wider window explains keeps the
//   plain disparity instead), then a plane smoothing of the sub-pixel disparities among the
//   neighbours close to each pixel's own (it changes values only, never which pixels are valid).
// Disparity k counts from dmin: d = dmin + k. A cost for a right pixel outside the image is the
// census bit count (the largest possible cost). Every L_r fits in 8 bits because P2 + bits <= 255
// (Validate() enforces it), so the fast kernels aggregate 32 disparities per AVX2 instruction
// (64 per AVX-512 one).
//
// Buffers are allocated on the first frame of a given size and reused afterwards. Match runs the
// whole decode as two tasks on the pool (a top-down pass and a bottom-up pass, 4 paths each); the
// pass that reaches a row first computes its census and matching costs (kept in a cost volume for
// the other pass); each row is finished (combined, winner-take-all, checks) by whichever pass
// reaches it second. Speckle removal then runs on one band of rows per thread, the regions joined
// across the bands afterwards.

#include <algorithm>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "nslslam/core/enum_names.h"
#include "nslslam/core/image.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/depth/stereo_geometry.h"

namespace nsl::depth {

// The matching cost's census transform.
enum class Census {
  kFull,             // every window pixel against the centre
  kCentreSymmetric,  // centre-symmetric pairs: half the bits
};

}  // namespace nsl::depth

template <>
struct nsl::EnumNames<nsl::depth::Census> {
  static constexpr std::pair<depth::Census, const char*> kNames[] = {
      {depth::Census::kFull, "census"}, {depth::Census::kCentreSymmetric, "cs_census"}};
};

namespace nsl::depth {

struct SgmOptions {
  double min_depth = 0.2;
  double max_depth = 10.0;
  Census census = Census::kFull;
  int census_width = 9;
  int census_height = 7;
  int p1 = 11;
  int p2 = 120;
  int paths = 8;
  double uniqueness = 0.05;
  int lr_max_diff = 1;
  int speckle_size = 150;
  double speckle_max_diff = 1.0;
  bool subpixel = true;
  // Intensity refinement after the parabola (and speckle removal): a local affine fit of the
  // left window to the linearly interpolated right one, solved for the sub-pixel shift (see
  // SgmMatcher::Refine). Census costs lock the parabola towards whole pixels; this does not.
  bool refine = true;
  int refine_width = 7;
  int refine_height = 5;
  int refine_passes = 2;
  double refine_min_fit = 0.6;
  // Where the fit fails (R^2 < refine_min_fit, a move beyond 1 px, no positive gain) in a flat
  // window, one whose RMS residual at the plain disparity is below this many grey levels, the fit
  // is tried again at the plain disparity over a wide window (RefineWideRadius: 15 x 11 for
  // 7 x 5): where that window has contrast (an RMS of at least twice this) and fits (R^2 >=
  // refine_min_fit), the plain disparity stays. Between the dots of real IR a window holds next
  // to no signal (0.5-1 grey level RMS on the D435i pair), so no disparity reaches
  // refine_min_fit there and the fit test alone left a lattice of holes; the wide window holds
  // the dots that made SGM's match. Inside a textureless region (a projector shadow, a rendered
  // wall) the wide window is flat as well, and the pixel is invalid, as is every failed fit in a
  // window with contrast. 0 = every failed fit is invalid (the behaviour before this option).
  double refine_max_residual = 1.5;
  // Plane smoothing after the refinement: each valid disparity c becomes the value at its pixel
  // of a least-squares plane through the valid disparities within smooth_max_diff of c, sampled
  // every smooth_step px in the (2 smooth_radius + 1)^2 window around it (9 x 9 sampled 5 x 5 by
  // default), where at least smooth_min_share of the samples are such inliers (else c stays; a
  // plane that would move c by more than smooth_max_diff, or to 0 or below, is not taken either).
  // The refinement's window is small against the dots (a 7 x 5 window holds about one D435 dot), so
  // neighbouring disparities scatter by 0.1-0.3 px; the plane averages them within a surface and,
  // through the inlier bound, not across a step of more than smooth_max_diff. Sampling every second
  // pixel keeps nearly all of the gain at a third of the cost (neighbouring refinement windows
  // overlap). It never changes which pixels are valid.
  bool smooth = true;
  int smooth_radius = 4;
  int smooth_step = 2;
  double smooth_max_diff = 1.5;
  double smooth_min_share = 0.3;
  bool hole_filling = false;

  // Throws nsl::Error naming the field, e.g. "p1 must be >= 0, got -1".
  void Validate() const;
  int CensusBits() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("min_depth", min_depth, "nearest depth searched (m); sets the largest disparity");
    v("max_depth", max_depth, "farthest depth searched (m); sets the smallest disparity");
    v("census", census, "matching cost: full census or centre-symmetric census");
    v("census_width", census_width,
      "census window width (odd; width x height gives at most 64 comparisons)");
    v("census_height", census_height, "census window height (odd)");
    v("p1", p1, "SGM penalty for a 1 px disparity change");
    v("p2", p2, "SGM penalty for larger disparity changes (p1 < p2, p2 + census bits <= 255)");
    v("paths", paths, "aggregation paths: 8 or 4");
    v("uniqueness", uniqueness,
      "uniqueness ratio: best <= (1 - u) * second best outside best +-1; 0 = off");
    v("lr_max_diff", lr_max_diff, "left-right check tolerance (px); negative = off");
    v("speckle_size", speckle_size, "remove connected regions smaller than this (px); 0 = off");
    v("speckle_max_diff", speckle_max_diff, "max disparity step inside a speckle region (px)");
    v("subpixel", subpixel, "sub-pixel refinement by a parabola fit");
    v("refine", refine, "intensity refinement of the sub-pixel disparity (affine window fit)");
    v("refine_width", refine_width, "refinement window width (px; odd, <= 15)");
    v("refine_height", refine_height, "refinement window height (px; odd, <= 15)");
    v("refine_passes", refine_passes, "refinement Gauss-Newton passes (1..5)");
    v("refine_min_fit", refine_min_fit,
      "refinement: a fit that explains less than this share of the window variance (R^2) "
      "fails; 0 = none fails on R^2");
    v("refine_max_residual", refine_max_residual,
      "refinement: a failed fit in a flat window (RMS residual below this, grey levels) keeps the "
      "plain disparity where a wide window fits; else the pixel is invalid; 0 = always invalid");
    v("smooth", smooth,
      "plane smoothing of the sub-pixel disparities among the neighbours within smooth_max_diff");
    v("smooth_radius", smooth_radius,
      "smoothing window radius (px, 1..8; a multiple of smooth_step)");
    v("smooth_step", smooth_step, "smoothing: sample every this many px of the window (>= 1)");
    v("smooth_max_diff", smooth_max_diff,
      "smoothing: a sample is an inlier within this of the centre's disparity (px, > 0)");
    v("smooth_min_share", smooth_min_share,
      "smoothing: the share of the window's samples that must be inliers, else unchanged (0..1]");
    v("hole_filling", hole_filling, "fill invalid pixels from the farther row neighbour (a guess)");
  }
};

// The wide window of the refinement's flat-window test (SgmOptions::refine_max_residual): radius
// 2 r + 1 for a refinement window of radius r, at most 7 (7 x 5 -> 15 x 11), so that it reaches
// the dots around a flat window.
inline int RefineWideRadius(int r) { return std::min(7, 2 * r + 1); }

// The searched disparities d in [min, min + count): count is a multiple of 32, at most 256.
struct DisparityRange {
  int min = 0;
  int count = 0;
  int max() const { return min + count - 1; }
};
// From a depth range and the rig's geometry: disparities fx_b / z - cx_offset for z in
// [min_depth, max_depth], so a principal-point offset shifts the whole range by -cx_offset. The
// matcher searches d >= 0 only: where the far end needs disparities below 0 (cx_offset > 0) the
// range starts at 0, lowering the farthest depth searched (a log warning). Clamps to the image
// width and to 256 disparities (raising the nearest depth, a log warning). Throws nsl::Error when
// no depth of the range has a disparity the matcher can find (all of them <= 1 px, or all beyond
// the image width), naming the depth range and the offset.
DisparityRange DisparityRangeFor(const StereoGeometry& geometry, double min_depth, double max_depth,
                                 int image_width);

struct SgmResult {
  ImageF32 disparity;   // px, 0 = invalid
  ImageF32 confidence;  // 0..1, 0 where invalid
  Image<int16_t> raw;   // winner-take-all k + dmin before any check, -1 never happens
  // Match: ms_census is the set-up only (the census runs inside the aggregation, per row).
  double ms_census = 0, ms_aggregate = 0, ms_post = 0;
  int refine_rejected = 0;  // pixels the intensity refinement invalidated
  int refine_kept = 0;      // pixels whose fit failed that kept the plain disparity
};

// Which kernels run: "avx512" when the CPU has AVX-512 F and BW, else "avx2" when it has AVX2
// (and the build could compile them), else "sse2" (x86-64 baseline) or "scalar". The avx512 set
// hands disparity counts that are not a multiple of 64 to the avx2 one.
std::string SgmKernelName();
// Whether SgmMatcher can run the named kernels here ("auto" and "scalar" always).
bool SgmKernelAvailable(const std::string& name);

class SgmMatcher {
 public:
  // kernel: "auto" | "avx512" | "avx2" | "sse2" | "scalar" (tests compare them).
  SgmMatcher(const SgmOptions& options, ThreadPool& pool, const std::string& kernel = "auto");
  ~SgmMatcher();
  SgmMatcher(const SgmMatcher&) = delete;
  SgmMatcher& operator=(const SgmMatcher&) = delete;

  const SgmOptions& options() const { return options_; }
  const std::string& kernel() const;

  // left and right are rectified 8-bit images of one size. Reuses `out`'s images.
  void Match(const ImageU8& left, const ImageU8& right, const DisparityRange& range,
             SgmResult* out);
  // For tests: the aggregated costs S of the last Match, row-major [y][x][k] (height*width*count),
  // filled only when enabled before Match.
  void KeepAggregatedCosts(bool keep) { keep_volume_ = keep; }
  const std::vector<uint16_t>& aggregated_costs() const { return volume_debug_; }

  // Stages, exposed for the micro-benchmarks (Match calls them in this order).
  void Census(const ImageU8& left, const ImageU8& right);
  void Aggregate(const DisparityRange& range, SgmResult* out);
  // Speckle removal; then, given the images (Match passes them) and with options.refine, the
  // intensity refinement (Refine); then the plane smoothing (Smooth) when enabled; then hole
  // filling when enabled.
  void PostProcess(const DisparityRange& range, SgmResult* out, const ImageU8* left = nullptr,
                   const ImageU8* right = nullptr);
  // The intensity refinement alone, in place on out's disparity and confidence: per valid pixel,
  // refine_passes Gauss-Newton passes of L(x+i, y+j) = a * R(x+i-d, y+j) + b over the window
  // (R linearly interpolated along its row), each moving d by at most 0.5 px. The fit fails for
  // pixels it moves by more than 1 px or whose R^2 is below refine_min_fit: they keep the plain
  // disparity where the first pass's RMS residual is below refine_max_residual and the wide
  // window fits (SgmOptions::refine_max_residual), else become invalid. Pixels whose window
  // leaves the image keep their disparity.
  void Refine(const ImageU8& left, const ImageU8& right, SgmResult* out);
  // The plane smoothing alone, in place on out's disparity (SgmOptions::smooth_radius and the
  // fields after it): values change, validity and confidence do not.
  void Smooth(SgmResult* out);
  // The matching cost alone (every row, in parallel), for the micro-benchmarks; after Census.
  void CostOnly(const DisparityRange& range);

  struct Impl;

 private:
  void Prepare(const DisparityRange& range);  // sizes buffers, right census planes
  void RemoveSpeckles(int width, int height, float* disparity, float* confidence);
  // Speckle removal in row bands: the regions of rows [y0, y1) (a BFS that stays in the band;
  // the small ones that touch no band boundary are removed at once), then the join.
  void LabelBand(int band, int y0, int y1, int width, int height, float* disparity,
                 float* confidence);
  void JoinBands(int width, float* disparity, float* confidence);
  void SizeFor(const ImageU8& left, const ImageU8& right);  // checks the images, sizes buffers
  // Aggregate; with the images (the fused decode of Match) the census of a row is computed by
  // the pass that claims the row, else Census must have run.
  void AggregateRows(const DisparityRange& range, SgmResult* out, const ImageU8* left,
                     const ImageU8* right);
  SgmOptions options_;
  ThreadPool& pool_;
  std::unique_ptr<Impl> impl_;
  bool keep_volume_ = false;
  std::vector<uint16_t> volume_debug_;
};

}  // namespace nsl::depth
