#pragma once
// Depth-centric frame-to-model tracking (the paper's Sec. 3.3): GICP of the current depth frame
// against the map target's Gaussians, plus sparse RGB anchors with the adaptive weight alpha, a
// constant-velocity initial guess, the keyframe policy, and an explicit LOST status.
//
// Tracking results are data. A frame whose alignment is not trustworthy (too few valid depth
// points, too few correspondences, a low inlier ratio, a non-finite or implausibly large
// correction) is reported as kLost with a reason; its pose is the motion-model prediction, it is
// never made a keyframe, and the next frame re-localises against the map with a wider first gate
// (and from the anchors' RANSAC pose when they have one).

#include <memory>
#include <string>
#include <vector>

#include "nslslam/core/camera.h"
#include "nslslam/core/image.h"
#include "nslslam/core/se3.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/tracking/anchors.h"
#include "nslslam/tracking/gicp.h"
#include "nslslam/tracking/map_target.h"
#include "nslslam/tracking/options.h"

namespace nsl::tracking {

enum class TrackingStatus {
  kInitialized,  // first frame: defines the map at the initial pose
  kOk,
  kLost,
};
const char* ToString(TrackingStatus status);

enum class KeyframeKind { kNone, kFirst, kTracking, kMapping };
const char* ToString(KeyframeKind kind);

struct TrackingResult {
  int frame = -1;
  TrackingStatus status = TrackingStatus::kLost;
  std::string reason;  // why LOST (empty otherwise)
  bool converged = false;
  int iterations = 0;
  int source_points = 0;
  int correspondences = 0;
  double inlier_ratio = 0;        // == overlap with the map at the fine gate
  int anchor_candidates = 0;      // 3D-3D matches before RANSAC
  int anchor_count = 0;           // RANSAC inliers used in the solve (0 when the term is off)
  double alpha = 0;               // the anchor weight of the last iteration
  double fitness_error = 0;       // RMS |T p - mu| over the fine-gate correspondences (m)
  int degenerate_directions = 0;  // unconstrained directions kept at the prediction (0..6)
  double geo_weakest_ratio = 0;   // the dense term's conditioning (GicpResult::geo_weakest_ratio)
  // OK, but depth alone left a direction nearly unobserved and no anchors constrained it
  // (TrackingOptions::weak_view_ratio): the pose may drift in that direction.
  bool weak_view = false;
  bool relocalized = false;       // this frame followed a LOST frame
  KeyframeKind keyframe = KeyframeKind::kNone;
  SE3 world_from_cam;
  SE3 predicted;  // the initial guess
  uint64_t map_version = 0;
  // Wall time of the stages (ms).
  double ms_source = 0, ms_target = 0, ms_anchors = 0, ms_align = 0, ms_total = 0;
  bool ok() const { return status != TrackingStatus::kLost; }
};

struct TrackingInput {
  int frame = 0;
  const DepthImage* depth = nullptr;  // required (metres, RGB camera)
  const ImageRgb8* rgb = nullptr;     // needed for anchors; optional otherwise
};

class Tracker {
 public:
  // camera: the depth/RGB camera; initial_pose: world_from_cam of the first frame.
  Tracker(const PinholeCamera& camera, const TrackerConfig& config, const MapTarget& map,
          ThreadPool& pool, const SE3& initial_pose = SE3());
  ~Tracker();
  Tracker(const Tracker&) = delete;
  Tracker& operator=(const Tracker&) = delete;

  // Tracks one frame. When result.keyframe != kNone the caller adds the frame to the map at
  // result.world_from_cam (the tracker keeps that keyframe's features for anchors).
  TrackingResult Track(const TrackingInput& input);

  const TrackerConfig& config() const { return config_; }

 private:
  struct KeyframeFeatures {
    int frame = 0;
    SE3 world_from_cam;
    FeatureSet features;
  };
  // predicted: world_from_cam expected for the current frame (guided matching), or null
  // (exhaustive matching).
  std::vector<Anchor> MakeAnchors(const FeatureSet& current, const SE3* predicted, int* candidates,
                                  RansacResult* ransac) const;

  PinholeCamera camera_;
  TrackerConfig config_;
  const MapTarget& map_;
  ThreadPool& pool_;
  SE3 initial_pose_;
  std::unique_ptr<FeatureExtractor> extractor_;
  std::unique_ptr<PreparedTarget> target_;
  std::vector<KeyframeFeatures> keyframe_features_;
  int frames_ = 0;
  bool have_last_ = false, have_velocity_ = false, last_lost_ = false;
  SE3 last_pose_;
  SE3 velocity_;  // cam_{k-1}_from_cam_k of the last tracked motion
  int last_mapping_keyframe_ = 0;
};

}  // namespace nsl::tracking
