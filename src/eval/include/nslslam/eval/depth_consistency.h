#pragma once
// A reference-free check of a trajectory on real data: how well it makes the sequence's own depth
// images agree with each other. Frame b's depth, moved into frame a by a_from_b =
// world_from_a^-1 world_from_b, should land on frame a's depth where both see the same surface.
// Its agreement over pairs `baseline` frames apart measures the trajectory's local accuracy
// without trusting a reference: a reference built by another tracker (7-Scenes' KinectFusion
// poses) can be checked the same way, and a step in it shows as one pair that disagrees.

#include <string>
#include <vector>

#include "nslslam/core/camera.h"
#include "nslslam/core/image.h"
#include "nslslam/core/se3.h"

namespace nsl::eval {

struct ConsistencyOptions {
  // Pair distances in frames, space-separated, ascending.
  std::string baselines = "1 10 30";
  int pixel_stride = 3;
  double inlier_distance = 0.01;
  double min_depth = 0.1;
  double max_depth = 8.0;
  // A pair is a suspect step of the reference when the reference's median disagreement exceeds
  // suspect_factor times the estimate's plus suspect_margin (and the other way round for the
  // estimate).
  double suspect_factor = 2.0;
  double suspect_margin = 0.003;

  // Throws nsl::Error naming the field.
  void Validate() const;
  std::vector<int> BaselineList() const;  // parsed and validated
  template <typename V>
  void VisitFields(V&& v) {
    v("baselines", baselines, "pair distances in frames, space-separated, ascending");
    v("pixel_stride", pixel_stride, "pixel step in x and y over the moved depth image");
    v("inlier_distance", inlier_distance,
      "a moved depth pixel agrees when within this of the other frame's depth (m)");
    v("min_depth", min_depth, "ignore depth below this (m)");
    v("max_depth", max_depth, "ignore depth above this (m)");
    v("suspect_factor", suspect_factor,
      "a pair is a suspect step of one trajectory when its disagreement exceeds this times the "
      "other's (plus suspect_margin)");
    v("suspect_margin", suspect_margin, "see suspect_factor (m)");
  }
};

// One pair's agreement: over the pixels of b (every pixel_stride-th in x and y) with depth in
// range that land inside a, in front of it, on a pixel with depth in range.
struct PairAgreement {
  int count = 0;                // such pixels
  double median_abs_error = 0;  // median |z_a - z of b's point in a| (m)
  double inlier_fraction = 0;   // share within inlier_distance
  bool measured() const { return count > 0; }
};

// Frame b's depth moved into frame a (same camera) by a_from_b, against frame a's depth.
PairAgreement MeasurePairAgreement(const DepthImage& a, const DepthImage& b,
                                   const PinholeCamera& camera, const SE3& a_from_b,
                                   const ConsistencyOptions& options);

// The pairs of one baseline: the median of their medians and the mean inlier fraction, over the
// measured pairs.
struct BaselineAgreement {
  int baseline = 0;
  int pairs = 0;
  double median_abs_error = 0;
  double inlier_fraction = 0;
};
BaselineAgreement Summarize(int baseline, const std::vector<PairAgreement>& pairs);

}  // namespace nsl::eval
