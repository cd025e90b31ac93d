#pragma once
// Sparse visual anchors: keypoints on the RGB image (never on IR, whose projected dots corrupt
// features), back-projected with valid depth, matched between the current frame and the latest
// keyframes (ratio test + mutual check), and filtered geometrically by RANSAC on the 3D-3D pairs.
// OpenCV does the detection and description behind this interface (it is a private dependency).

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "nslslam/core/camera.h"
#include "nslslam/core/image.h"
#include "nslslam/core/rig.h"
#include "nslslam/core/se3.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/tracking/options.h"

namespace nsl::tracking {

// Keypoints with depth of one image; descriptors row-major, one row per keypoint.
struct FeatureSet {
  Detector detector = Detector::kOrb;
  std::vector<Eigen::Vector2f> pixels;  // in the colour image
  // Where each keypoint was detected in the image (pixels, unless a rolling shutter moved them
  // to the middle row's instant); its y is the row that exposed it.
  std::vector<Eigen::Vector2f> detected;
  std::vector<Eigen::Vector3f> points;  // camera frame
  // Pyramid scale of each keypoint (>= 1: its localisation error grows with it); ORB: 1.2^level,
  // other detectors 1.
  std::vector<float> scales;
  bool binary = true;       // Hamming descriptors (orb, akaze) or float L2 (sift)
  int descriptor_size = 0;  // bytes per row (binary) or floats per row
  std::vector<uint8_t> binary_descriptors;
  std::vector<float> float_descriptors;
  size_t size() const { return points.size(); }
};

// A colour camera's rolling shutter: its rows were exposed one after another over `readout`
// seconds, row y at readout ((y + 0.5) / height - 0.5) after the middle of the image, while the
// camera moved with `twist` (its motion per second in its own frame, SE3::Log's order). Without
// a readout or a twist the shutter is treated as global.
struct RollingShutter {
  double readout = 0;  // s
  std::optional<Vec6> twist;
  bool active() const { return readout != 0 && twist.has_value(); }
  // cam_middle_from_cam_row: the camera that exposed image row y (continuous) seen from the one
  // that exposed the middle of the image.
  SE3 MiddleFromRow(double y, int height) const;
};

class FeatureExtractor {
 public:
  explicit FeatureExtractor(const AnchorOptions& options);
  ~FeatureExtractor();
  FeatureExtractor(const FeatureExtractor&) = delete;
  FeatureExtractor& operator=(const FeatureExtractor&) = delete;
  // Keypoints of the RGB image that have valid, locally smooth depth (3x3 spread < 5 % of z).
  // depth_from_rgb: the depth instant's camera from the colour exposure's (the two streams are
  // taken at different times): a keypoint's depth is read where its ray, so moved, meets the
  // depth image (one fixed-point step from the rotated ray), and its point is that depth
  // pixel's. pixels keep the colour image's coordinates. With an active rolling shutter each
  // keypoint's ray starts from the camera that exposed its row (depth_from_rgb *
  // MiddleFromRow), and its pixel is where its point is seen from the middle row's camera: the
  // keypoints are those of a global-shutter image exposed at the middle of the readout.
  FeatureSet Extract(const ImageRgb8& rgb, const DepthImage& depth, const PinholeCamera& camera,
                     const SE3& depth_from_rgb = SE3(), const RollingShutter& shutter = {});

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

struct FeatureMatch {
  int query = -1, train = -1;
  float distance = 0;
  float confidence = 0;  // 1 - best / second-best distance, in (0, 1]
};

// Which kernels compare binary descriptors in MatchFeatures by default: "avx512" (AVX-512 F and
// VPOPCNTDQ, eight train rows per step) when the CPU has them, else "popcnt" (the POPCNT
// instruction, which the x86-64 baseline lacks) when it has that, else "scalar" (portable
// popcount; the reference). The avx512 set takes 256-bit descriptors (ORB) and hands other sizes
// to the popcnt one. All give the same matches in the same order.
std::string BinaryMatchKernelName();
// Whether MatchFeatures can run the named kernels here ("auto" and "scalar" always).
bool BinaryMatchKernelAvailable(const std::string& name);

// Best matches query -> train passing the ratio test (best < ratio * second best), and, with
// mutual, also the best match train -> query; ties go to the smaller index. Binary descriptors
// are compared exhaustively by popcount (in parallel over query blocks when a pool is given),
// float ones with OpenCV's brute-force matcher. kernel: "auto" | "avx512" | "popcnt" | "scalar",
// the binary kernels (tests compare them; float descriptors ignore it). Throws nsl::Error when
// the descriptor kinds differ, or for an unknown kernel or one this CPU/build cannot run.
std::vector<FeatureMatch> MatchFeatures(const FeatureSet& query, const FeatureSet& train,
                                        double ratio, bool mutual, ThreadPool* pool = nullptr,
                                        const std::string& kernel = "auto");

// The same matching restricted to pairs whose pixels are close: query feature i and train
// feature j are compared only when |query.pixels[i] - train_predicted[j]| <= radius, where
// train_predicted holds where each train feature is expected in the query image (non-finite:
// not visible). Ratio test and mutual check are taken over those candidates. Guided by a pose
// prediction this compares a few dozen pairs per feature instead of all of them. Binary
// descriptors only (throws otherwise, or when train_predicted has the wrong size).
std::vector<FeatureMatch> MatchFeaturesGuided(const FeatureSet& query, const FeatureSet& train,
                                              const std::vector<Eigen::Vector2f>& train_predicted,
                                              double radius, double ratio, bool mutual);

// Least-squares rigid b_from_a over the given pairs (Kabsch); identity for fewer than 3 pairs.
SE3 FitRigid(const std::vector<Vec3>& a, const std::vector<Vec3>& b, const std::vector<int>& idx);

struct RansacResult {
  bool ok = false;           // a model with at least 3 inliers was found
  SE3 b_from_a;              // refitted on the inliers
  std::vector<int> inliers;  // ascending
};
// RANSAC over 3-point rigid fits: inliers have |b_from_a a - b| < threshold. Deterministic for a
// seed.
RansacResult RansacRigid(const std::vector<Vec3>& a, const std::vector<Vec3>& b, double threshold,
                         int iterations, uint64_t seed);

}  // namespace nsl::tracking
