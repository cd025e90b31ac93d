#pragma once
// Depth-centric frame-to-model tracking (the paper's Sec. 3.3): GICP of the current depth frame
// against the map target's Gaussians, plus sparse RGB anchors with the adaptive weight alpha, a
// constant-velocity initial guess, the keyframe policy, and an explicit LOST status.
//
// Tracking results are data. A frame whose alignment is not trustworthy (too few valid depth
// points, too few correspondences, a low inlier ratio, a non-finite or implausibly large
// correction) is reported as kLost with a reason; its pose is the motion-model prediction, it is
// never made a keyframe, and the next frame re-localises against the map with a wider first gate
// (and from the anchors' RANSAC pose when they have one). A correction too large for the start it
// came from is never applied: the frame is first re-tracked from the last pose and without the
// anchors, and is LOST only when none of those is supported either.

#include <cmath>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "nslslam/core/camera.h"
#include "nslslam/core/image.h"
#include "nslslam/core/map.h"
#include "nslslam/core/se3.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/tracking/anchors.h"
#include "nslslam/tracking/gicp.h"
#include "nslslam/tracking/options.h"

namespace nsl::tracking {

enum class TrackingStatus {
  kInitialized,  // first frame: defines the map at the initial pose
  kOk,
  kLost,
};

// Why a frame is LOST: the judge's verdict on an alignment the data cannot support.
enum class LostReason {
  kNone,
  kTooFewDepthPoints,      // fewer valid depth points than tracking.min_source_points
  kNonFinitePose,          // the alignment produced a non-finite pose
  kTooFewCorrespondences,  // fewer than tracking.gicp.min_correspondences at the fine gate
  kLowInlierRatio,         // overlap with the map below tracking.min_inlier_ratio
  kCorrectionTooLarge,     // moved farther from the prediction than tracking.max_correction_*
  kNotRelocalized,  // lost for longer than relocalize.max_predicted_frames and not re-localised
};

enum class KeyframeKind { kNone, kFirst, kTracking, kMapping };

// A sensor driver that misses a frame can send the previous image again (the Kinect v1 streams of
// 7-Scenes repeat a depth image about once in 90 frames, a colour image more rarely).
enum class RepeatedImage {
  kNone,
  kDepth,  // the depth image equals the last frame's (the colour image may too)
  kRgb,    // only the colour image does
};

}  // namespace nsl::tracking

template <>
struct nsl::EnumNames<nsl::tracking::TrackingStatus> {
  static constexpr std::pair<tracking::TrackingStatus, const char*> kNames[] = {
      {tracking::TrackingStatus::kInitialized, "initialized"},
      {tracking::TrackingStatus::kOk, "ok"},
      {tracking::TrackingStatus::kLost, "lost"}};
};
template <>
struct nsl::EnumNames<nsl::tracking::LostReason> {
  static constexpr std::pair<tracking::LostReason, const char*> kNames[] = {
      {tracking::LostReason::kNone, "none"},
      {tracking::LostReason::kTooFewDepthPoints, "too_few_depth_points"},
      {tracking::LostReason::kNonFinitePose, "non_finite_pose"},
      {tracking::LostReason::kTooFewCorrespondences, "too_few_correspondences"},
      {tracking::LostReason::kLowInlierRatio, "low_inlier_ratio"},
      {tracking::LostReason::kCorrectionTooLarge, "correction_too_large"},
      {tracking::LostReason::kNotRelocalized, "not_relocalized"}};
};
template <>
struct nsl::EnumNames<nsl::tracking::RepeatedImage> {
  static constexpr std::pair<tracking::RepeatedImage, const char*> kNames[] = {
      {tracking::RepeatedImage::kNone, "none"},
      {tracking::RepeatedImage::kDepth, "depth"},
      {tracking::RepeatedImage::kRgb, "rgb"}};
};
template <>
struct nsl::EnumNames<nsl::tracking::KeyframeKind> {
  static constexpr std::pair<tracking::KeyframeKind, const char*> kNames[] = {
      {tracking::KeyframeKind::kNone, "none"},
      {tracking::KeyframeKind::kFirst, "first"},
      {tracking::KeyframeKind::kTracking, "tracking"},
      {tracking::KeyframeKind::kMapping, "mapping"}};
};

namespace nsl::tracking {

// Wall time of the tracking stages of one frame (ms).
struct TrackingTimes {
  double source = 0, target = 0, anchors = 0, align = 0, total = 0;
};

struct TrackingResult {
  int frame = -1;
  TrackingStatus status = TrackingStatus::kLost;
  LostReason lost_reason = LostReason::kNone;
  std::string lost_detail;  // the LOST verdict with its numbers (empty otherwise)
  // The alignment (GICP + anchors) as it came out; default when the frame was not aligned (too
  // few depth points, the first frame). alignment.inlier_ratio is the overlap with the map.
  GicpResult alignment;
  int source_points = 0;
  int anchor_candidates = 0;  // 3D-3D matches before RANSAC
  // OK, but depth alone left a direction nearly unobserved and no anchors constrained it
  // (TrackingOptions::weak_view_ratio): the pose may drift in that direction.
  bool weak_view = false;
  // This frame followed a LOST frame, or its pose came from re-localising against earlier
  // keyframes (TrackerConfig::relocalize) after the camera jumped.
  bool relocalized = false;
  // LOST, and its pose was interpolated between the poses around the loss once tracking recovered
  // (set by the pipeline; the motion model's extrapolation until then).
  bool bridged = false;
  // Tracked in a new map of its own after a long loss (set by the pipeline): the camera had moved
  // where no remembered keyframe looked. Its pose was moved into the world when tracking
  // re-localised against the old keyframes and the new map joined the old one.
  bool new_map = false;
  // The alignment from the prediction proposed a correction too large to trust and this start
  // was kept instead ("the last pose", "the prediction without anchors", ...); empty otherwise.
  std::string retracked;
  // The colour-depth time offset this frame's keypoints were compensated with (ms; see
  // AnchorOptions::rgb_time_offset_ms), as estimated up to the previous frame.
  double rgb_time_offset_ms = 0;
  KeyframeKind keyframe = KeyframeKind::kNone;
  // An image equal to the last frame's (TrackingOptions::repeated_images).
  RepeatedImage repeated = RepeatedImage::kNone;
  SE3 world_from_cam;
  SE3 predicted;  // the initial guess
  // The depth instant's camera (world_from_cam's) from the colour exposure's: the motion over the
  // colour-depth time offset that the accepted pose implies (identity without an offset or a
  // motion model). What the backend places and reprojects this frame's keypoints with.
  SE3 depth_from_rgb;
  // The colour camera's rolling shutter over this frame: its readout and the motion model's
  // twist that the keypoints were moved to the middle row with (what the backend extracts with).
  RollingShutter rgb_shutter;
  uint64_t map_version = 0;
  TrackingTimes ms;
  bool ok() const { return status != TrackingStatus::kLost; }
};

struct TrackingInput {
  int frame = 0;
  const DepthImage* depth = nullptr;  // required (metres, RGB camera)
  const ImageRgb8* rgb = nullptr;     // needed for anchors; optional otherwise
  // Seconds: turns the motion model's per-frame motion into a rate for the colour-depth time
  // offset; non-finite (unknown) leaves keypoints uncompensated.
  double timestamp = NAN;
};

class Tracker {
 public:
  // camera: the depth/RGB camera; initial_pose: world_from_cam of the first frame.
  Tracker(const PinholeCamera& camera, const TrackerConfig& config, const Map& map,
          ThreadPool& pool, const SE3& initial_pose = SE3());
  ~Tracker();
  Tracker(const Tracker&) = delete;
  Tracker& operator=(const Tracker&) = delete;

  // Tracks one frame. When result.keyframe != kNone the caller adds the frame to the map at
  // result.world_from_cam (the tracker keeps that keyframe's features for anchors).
  TrackingResult Track(const TrackingInput& input);

  // Backend feedback between frames: the map's keyframes moved to `keyframes` (the tracker's
  // anchor keyframes among them follow) and the world of the tracked poses moved by
  // new_world_from_old, so that the next frame is predicted where the corrected map expects it.
  void CorrectPoses(const SE3& new_world_from_old, const std::vector<KeyframePose>& keyframes);

  // A map that `other` tracked on its own (after a loss, where no keyframe of this tracker's had
  // looked) was moved into this tracker's world by world_from_other: its keyframes' features join
  // this tracker's, in frame order, for anchors and re-localisation.
  void AdoptKeyframes(const Tracker& other, const SE3& world_from_other);

  const TrackerConfig& config() const { return config_; }

 private:
  struct KeyframeFeatures {
    int frame = 0;
    SE3 world_from_cam;
    FeatureSet features;
    // How its keypoints were compensated for the colour-depth time offset: the depth camera from
    // the colour exposure then, and the camera's twist (per second, cam_{k-1}_from_cam_k; the
    // first keyframe's comes from the next frame's motion).
    SE3 depth_from_rgb;
    std::optional<Vec6> twist;
    // The rolling shutter its keypoints were moved to the middle row with.
    RollingShutter shutter;
  };
  // What the frame brings to the alignment: its depth cloud, its keypoints, the map's target.
  struct PreparedFrame {
    PreparedCloud source;
    FeatureSet features;
    bool anchors_on = false;
    SE3 depth_from_rgb;  // as in KeyframeFeatures
    std::optional<Vec6> twist;
    RollingShutter shutter;  // as in KeyframeFeatures
    // The colour exposure's motion tied to the pose being solved (a non-zero offset and a motion
    // model); the accepted pose replaces the guess in depth_from_rgb, twist and the points.
    std::optional<AnchorExposure> exposure;
  };
  // Where an anchor came from: the current keypoint and the keyframe's.
  struct AnchorSource {
    int query = -1, keyframe = -1, train = -1;
  };
  struct AnchorMatch {
    std::vector<Anchor> anchors;
    std::vector<AnchorSource> sources;  // one per anchor
    RansacResult ransac;
    // Exhaustive matches against the history's best keyframes (Relocalize): the RANSAC pose is
    // evidence of its own, independent of the motion model.
    bool relocalization = false;
    // Relocalize ran for this frame and found nothing (re-tracking would repeat it in vain).
    bool relocalization_tried = false;
  };

  // The steps of Track, in order.
  SE3 Predict() const;
  PreparedFrame PrepareFrame(const TrackingInput& in,
                             const std::shared_ptr<const MapSnapshot>& snap, TrackingResult* r);
  void Initialize(PreparedFrame& frame, TrackingResult* r);
  // depth_from_rgb of a frame with an exposure (frame.exposure) accepted at world_from_cam.
  SE3 ExposureAt(const SE3& world_from_cam, const PreparedFrame& frame) const;
  // Re-places an accepted frame's anchor points with the exposure at its pose (depth_from_rgb:
  // ExposureAt(world_from_cam, frame)).
  void SettleExposure(const SE3& world_from_cam, const SE3& depth_from_rgb,
                      PreparedFrame& frame) const;
  AnchorMatch MatchAnchors(const PreparedFrame& frame, TrackingResult* r) const;
  // Matches the frame's keypoints exhaustively against the remembered keyframes, verifies the
  // candidates with the most matches by RANSAC; nullopt unless tracking.relocalize.min_inliers
  // agree.
  std::optional<AnchorMatch> Relocalize(const PreparedFrame& frame) const;
  GicpResult Align(const PreparedFrame& frame, const AnchorMatch& anchors, const SE3& start,
                   bool use_anchors) const;
  // The verdict on an alignment from `start`: kNone when the data supports it and it lies within
  // the bound of both `start` and the last pose (of `start` alone when the start is a
  // re-localisation), else why not (and the detail).
  LostReason Judge(const GicpResult& alignment, const SE3& start, std::string* detail,
                   bool relocalized_start = false) const;
  // Whether `to` is within tracking.max_correction_* of `from` (scaled by the frames lost since the
  // last accepted one); writes the verdict's detail when not and detail is given.
  // Whether the alignment's overlap with the map (inlier ratio) is at least
  // tracking.fallback_overlap_share of the last accepted frame's; writes "what: ..." to detail
  // when not.
  bool OverlapsLikeATrackedFrame(const GicpResult& alignment, const char* what,
                                 std::string* detail) const;
  // aged: the bound grows with the frames lost (a start that is a prediction); false for a start
  // measured in this frame.
  bool WithinCorrectionBound(const SE3& from, const SE3& to, std::string* detail = nullptr,
                             const char* what = "correction from the start",
                             bool aged = true) const;
  // After a too-large correction: aligns again from the other starts; kNone and r->alignment set
  // when one is accepted, else kCorrectionTooLarge with `detail` extended.
  LostReason Retrack(const PreparedFrame& frame, const AnchorMatch& anchors, const SE3& first_start,
                     TrackingResult* r, std::string* detail);
  // The last frame was LOST: this one re-localises (wider gate, exhaustive matching).
  bool Relocalizing() const { return lost_streak_ > 0; }
  // Whether a LOST stretch can end by re-localisation (anchors and relocalize.keyframes on).
  bool CanRelocalize() const { return extractor_ != nullptr && config_.relocalize.keyframes > 0; }
  // Lost for longer than a short dropout of a moving camera (relocalize.max_predicted_frames) while
  // re-localisation is possible: the prediction no longer bounds the pose.
  bool LongLoss() const {
    return CanRelocalize() && lost_streak_ > config_.relocalize.max_predicted_frames;
  }
  // Compares the frame's images with the last frame's and keeps copies of them for the next.
  RepeatedImage RepeatOfLastImages(const TrackingInput& in);
  // A repeated depth image after an accepted frame, held (RepeatHandling::kHold): the last pose
  // again, the motion model and the map untouched.
  void RepeatLastPose(TrackingResult* r);
  void Lose(LostReason reason, std::string detail, TrackingResult* r);
  void Accept(PreparedFrame& frame, TrackingResult* r);
  void RememberKeyframe(int frame, const SE3& pose, PreparedFrame& prepared);
  // Keeps the latest max(anchor.keyframes, relocalize.keyframes) keyframes' features.
  void ForgetOldKeyframes();
  void UpdateMotionModel(const TrackingResult& r);
  // The motion model's twist per second (nullopt when unknown).
  std::optional<Vec6> Twist() const;
  // One Gauss-Newton step on the time offset from a turning frame's anchors before it is accepted
  // at `world_from_cam`: the reprojection residuals of the keyframes' points, each keyframe's and
  // the current colour camera moved along its own twist by the offset, at the pose the depth
  // alone gives; folded into an information-weighted mean.
  void EstimateRgbTimeOffset(const PreparedFrame& frame, const AnchorMatch& anchors,
                             const SE3& start, const SE3& world_from_cam);

  // predicted: world_from_cam expected for the current frame (guided matching), or null
  // (exhaustive matching). keyframes: indices into keyframe_features_ to match against.
  // sources: where each returned anchor came from.
  std::vector<Anchor> MakeAnchors(const FeatureSet& current, const SE3* predicted,
                                  const std::vector<size_t>& keyframes, int min_inliers,
                                  int ransac_iterations, int* candidates, RansacResult* ransac,
                                  std::vector<AnchorSource>* sources) const;
  // The latest tracking.anchor.keyframes of the remembered keyframes (indices).
  std::vector<size_t> AnchorKeyframes() const;

  PinholeCamera camera_;
  TrackerConfig config_;
  const Map& map_;
  ThreadPool& pool_;
  SE3 initial_pose_;
  std::unique_ptr<FeatureExtractor> extractor_;
  std::unique_ptr<PreparedTarget> target_;
  // The latest keyframes' features, oldest first: the anchors match the last
  // tracking.anchor.keyframes, a re-localisation all of them (tracking.relocalize.keyframes).
  std::vector<KeyframeFeatures> keyframe_features_;
  int frames_ = 0;
  bool have_last_ = false, have_velocity_ = false;
  int lost_streak_ = 0;  // LOST frames since the last accepted one
  SE3 last_pose_;
  double last_inlier_ratio_ = 1.0;  // the last accepted frame's overlap with the map
  SE3 velocity_;                    // cam_{k-1}_from_cam_k of the last tracked motion
  double velocity_seconds_ = NAN;   // the time velocity_ took (NaN: unknown)
  double last_timestamp_ = NAN, timestamp_ = NAN;  // of last_pose_ and of the current frame
  // The last frame's images (TrackingOptions::repeated_images).
  DepthImage last_depth_;
  ImageRgb8 last_rgb_;
  int last_mapping_keyframe_ = 0;
  // Colour-depth time offset and colour readout (s), and their estimate's information and
  // information-weighted sum (offset, readout).
  double rgb_time_offset_ = 0, rgb_readout_ = 0;
  Eigen::Matrix2d exposure_information_ = Eigen::Matrix2d::Zero();
  Eigen::Vector2d exposure_weighted_sum_ = Eigen::Vector2d::Zero();
};

}  // namespace nsl::tracking
