#pragma once
// Every threshold of depth-centric tracking, with the paper's defaults (../shared/DESIGN.md).
// Config sections (see src/app/main.cc): tracking, tracking.source, tracking.map, tracking.gicp,
// tracking.anchor, tracking.keyframes. `--set tracking.anchors=false` switches the anchor term off.

#include <string>
#include <vector>

#include "nslslam/core/enum_names.h"

namespace nsl::tracking {

// The keypoint detector and descriptor of the anchors (OpenCV).
enum class Detector { kOrb, kAkaze, kSift };

// Which keyframe's point a voxel of the depth map's snapshot keeps where several overlap.
enum class KeepInVoxel {
  kNewest,  // the latest keyframe: the map follows the most recent view of the surface
  kOldest,  // the earliest in the window: later keyframes only add surface not yet seen
};

// What a frame whose depth or colour image repeats the last frame's gets.
enum class RepeatHandling {
  kTrack,  // tracked as any frame
  kHold,   // a repeated depth image: the last pose, the motion model untouched; a repeated colour
           // image: tracked without anchors
};

// How the dense term weights a source point by its depth.
enum class DepthNoise {
  kNone,       // every point alike (the paper's GICP)
  kQuadratic,  // by 1 / sigma(z)^2 with sigma growing with z^2 (structured light, Kinect)
};

}  // namespace nsl::tracking

template <>
struct nsl::EnumNames<nsl::tracking::KeepInVoxel> {
  static constexpr std::pair<tracking::KeepInVoxel, const char*> kNames[] = {
      {tracking::KeepInVoxel::kNewest, "newest"}, {tracking::KeepInVoxel::kOldest, "oldest"}};
};
template <>
struct nsl::EnumNames<nsl::tracking::RepeatHandling> {
  static constexpr std::pair<tracking::RepeatHandling, const char*> kNames[] = {
      {tracking::RepeatHandling::kTrack, "track"}, {tracking::RepeatHandling::kHold, "hold"}};
};
template <>
struct nsl::EnumNames<nsl::tracking::DepthNoise> {
  static constexpr std::pair<tracking::DepthNoise, const char*> kNames[] = {
      {tracking::DepthNoise::kNone, "none"}, {tracking::DepthNoise::kQuadratic, "quadratic"}};
};

template <>
struct nsl::EnumNames<nsl::tracking::Detector> {
  static constexpr std::pair<tracking::Detector, const char*> kNames[] = {
      {tracking::Detector::kOrb, "orb"},
      {tracking::Detector::kAkaze, "akaze"},
      {tracking::Detector::kSift, "sift"}};
};

namespace nsl::tracking {

// A depth frame turned into a cloud with per-point covariances: pixel-grid subsampling, then
// voxel averaging, then covariances from the k nearest neighbours, normalised (see
// NormalizeCovariance in cloud.h). Used twice: for the tracked (source) frame and for the
// Gaussians the depth keyframe map makes from each keyframe.
struct CloudOptions {
  int pixel_stride = 0;
  double voxel_size = 0.05;
  int max_points = 20000;
  int neighbors = 10;
  double eigen_floor = 1e-3;
  double min_depth = 0.1;
  double max_depth = 8.0;

  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("pixel_stride", pixel_stride, "pixel step in x and y; 0 = auto (width / 212, at least 1)");
    v("voxel_size", voxel_size, "voxel edge for averaging the back-projected points (m); 0 = off");
    v("max_points", max_points, "upper bound on the points kept (regular thinning above it)");
    v("neighbors", neighbors, "k nearest neighbours for each point's covariance (self included)");
    v("eigen_floor", eigen_floor,
      "normalised covariance eigenvalues (divided by the middle one) are clamped to [floor, 1]");
    v("min_depth", min_depth, "ignore depth below this (m)");
    v("max_depth", max_depth, "ignore depth above this (m)");
  }
};

struct SourceOptions : CloudOptions {
  SourceOptions() { voxel_size = 0.05; }
};

// The depth keyframe map (DepthKeyframeMap): one Gaussian per downsampled keyframe point; the
// snapshot is the union of the latest keyframes, deduplicated on a voxel grid (newest keyframe
// wins).
struct DepthMapOptions : CloudOptions {
  DepthMapOptions() {
    voxel_size = 0.03;
    pixel_stride = 0;
    max_points = 60000;
  }
  double target_voxel = 0.03;
  KeepInVoxel keep = KeepInVoxel::kNewest;
  // Revisits: the snapshot also holds up to revisit_keyframes keyframes older than the window
  // whose camera was within revisit_radius of the newest keyframe's and looked the same way
  // (optical axes within revisit_angle_deg), nearest first. Where the camera comes back to a
  // place, the target then holds the surface as first seen, not only as the drifting window last
  // saw it. 0 keyframes = the window only.
  int revisit_keyframes = 0;
  double revisit_radius = 0.4;
  double revisit_angle_deg = 30.0;
  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    CloudOptions::VisitFields(v);
    v("target_voxel", target_voxel,
      "snapshot deduplication voxel (m): one Gaussian per voxel; 0 = off");
    v("keep", keep, "which keyframe's Gaussian a voxel keeps where keyframes overlap");
    v("revisit_keyframes", revisit_keyframes,
      "the target also holds up to this many older keyframes seen from near the newest one's "
      "pose (0 = the window only)");
    v("revisit_radius", revisit_radius,
      "revisits: largest distance between the camera centres (m)");
    v("revisit_angle_deg", revisit_angle_deg,
      "revisits: largest angle between the optical axes (deg)");
  }
};

// Dense term: GICP, E_geo = sum r^T (C_t + R C_s R^T)^-1 r, r = R p_s + t - mu_t.
struct GicpOptions {
  int max_iterations = 15;
  double coarse_gate = 0.12;
  double fine_gate = 0.03;
  int levels = 3;
  double relocalize_gate = 0.30;
  double rotation_eps = 1e-4;
  double translation_eps = 1e-4;
  double damping = 1e-6;
  double degeneracy_ratio = 0.002;
  // A prior towards the start (the motion model) of this fraction of H's largest eigenvalue, in
  // the degeneracy test's scaled frame: directions the data constrains far less than that stay
  // near the start (a wall and a floor leave their common line to it), the others barely move.
  double motion_prior_ratio = 0.003;
  // Below this the alignment is not trustworthy.
  int min_correspondences = 30;
  // The depth-noise weighting of source points: sigma(z) = noise_sigma0 + noise_k (z - noise_z0)^2
  // (Nguyen et al. 2012 for the Kinect v1: 1.2 mm + 1.9 mm/m^2 (z - 0.4 m)^2); each point's
  // weight is sigma(mean z)^2 / sigma(z)^2, so the weights average about 1 and alpha keeps its
  // scale.
  DepthNoise depth_noise = DepthNoise::kNone;
  double noise_sigma0 = 0.0012;
  double noise_k = 0.0019;
  double noise_z0 = 0.4;

  void Validate() const;
  std::vector<double> Gates(bool relocalize) const;  // the gating schedule, coarse to fine
  template <typename V>
  void VisitFields(V&& v) {
    v("max_iterations", max_iterations, "Gauss-Newton iterations per gating level");
    v("coarse_gate", coarse_gate, "correspondence distance gate of the first level (m)");
    v("fine_gate", fine_gate, "gate of the last level (m); also the keyframe overlap distance");
    v("levels", levels, "gating levels, geometric from coarse_gate to fine_gate");
    v("relocalize_gate", relocalize_gate, "extra first-level gate after a LOST frame (m)");
    v("rotation_eps", rotation_eps, "convergence: rotation update below this (rad)");
    v("translation_eps", translation_eps, "convergence: translation update below this (m)");
    v("damping", damping, "Levenberg damping relative to trace(H)/6");
    v("degeneracy_ratio", degeneracy_ratio,
      "directions of H with eigenvalue below this fraction of the largest are not updated (they "
      "keep the motion-model guess); 0 = plain Gauss-Newton");
    v("motion_prior_ratio", motion_prior_ratio,
      "prior towards the start, as a fraction of H's largest scaled eigenvalue (needs "
      "degeneracy_ratio > 0); 0 = none");
    v("min_correspondences", min_correspondences, "fewer correspondences: LOST");
    v("depth_noise", depth_noise, "weight source points by their depth noise");
    v("noise_sigma0", noise_sigma0, "depth noise: std at noise_z0 (m)");
    v("noise_k", noise_k, "depth noise: growth of the std with (z - noise_z0)^2 (1/m)");
    v("noise_z0", noise_z0, "depth noise: depth of the smallest std (m)");
  }
};

// Sparse term: RGB keypoints matched against the latest keyframes, RANSAC-filtered 3D-3D pairs,
// E_anc = sum c_j |R a_j + t - b_j|^2, weighted by alpha = clip(tr H_geo / tr H_anc, ...).
struct AnchorOptions {
  Detector detector = Detector::kOrb;
  int max_keypoints = 2048;
  // ORB's FAST corner threshold (OpenCV's default 20). Blurry, low-contrast texture (a painted
  // wall seen from 1.3 m) yields almost no corners at 20: when a detection finds fewer than
  // min_keypoints, it is repeated at fast_threshold_low (0 = never).
  int fast_threshold = 20;
  int fast_threshold_low = 5;
  int min_keypoints = 256;
  // Lowe's ratio test.
  double ratio = 0.8;
  bool mutual = true;
  int keyframes = 3;
  double search_radius = 0;
  int min_matches = 5;
  double ransac_threshold = 0.05;
  int ransac_iterations = 128;
  // For ablations.
  double fixed_alpha = 0.0;
  double alpha_min = 1e-3;
  double alpha_max = 1e3;
  // Multiplies the adaptive alpha after its clip (1 = the paper's balance of the two Hessians'
  // traces): the sensitivity of the paper's Table S1 (alpha x0.5 / x2, `nslslam sweep`) varies
  // the anchors' weight without replacing the adaptive rule by a fixed weight. fixed_alpha is
  // used as given.
  double alpha_scale = 1.0;
  double min_depth = 0.1;
  double max_depth = 8.0;
  // Depth-noise model of the anchors (0 = off: isotropic weights, as the paper). A keypoint's 3D
  // point has lateral std z * keypoint_noise_px / f and depth std z^2 * depth_noise_px / (f B)
  // (a disparity error of depth_noise_px on baseline B); each anchor is weighted by the inverse of
  // the sum of its two points' covariances, so noisy decoded depth at far keypoints constrains
  // mostly the lateral directions it measures well.
  // On by default: with isotropic weights and the adaptive alpha, far keypoints' decoded depth
  // (room2, SGM: 14 cm ATE after 40 frames, 1.5 cm with the model) dragged the pose.
  double depth_noise_px = 0.2;
  double keypoint_noise_px = 0.5;
  // 0.5 measured best of 0 / 0.5 / 1 / 2 on office1 and office2 with SGM depth.
  double keypoint_noise_scale_power = 0.5;
  double baseline = 0.0;
  // Colour and depth taken at different instants (unsynchronised streams, a colour clock that
  // runs late): keypoints are found in a colour image exposed rgb_time_offset_ms after the depth
  // (negative: before) while their 3D points come from the depth image. Each keypoint's ray is
  // rotated back to the depth instant with the motion model's angular velocity before its depth
  // is read. With estimate_rgb_time_offset the offset is estimated on line from the anchors'
  // reprojection residuals of accepted frames (only rotation makes it observable), starting from
  // rgb_time_offset_ms and bounded by max_rgb_time_offset_ms.
  double rgb_time_offset_ms = 0.0;
  bool estimate_rgb_time_offset = true;
  double max_rgb_time_offset_ms = 50.0;
  // The colour camera's rolling shutter: its rows are read out over this time, first to last
  // (0: a global shutter; -1: the sequence's, sequence.yaml's rgb_rolling_shutter_ms, 0 where it
  // gives none: a camera's readout is a property of the sensor, like its intrinsics). Each
  // keypoint is moved to the middle row's instant with the motion model
  // (FeatureExtractor::Extract). With estimate_rgb_rolling_shutter it is estimated on line
  // together with the time offset (the same residuals: a readout makes the offset depend on the
  // row), starting from this value and bounded by max_rgb_rolling_shutter_ms; off by default:
  // on the hand-held tier its estimates wandered (office1 8.2 cm, office2 47 cm against 1.3 and
  // 6.9 with the true readout given).
  double rgb_rolling_shutter_ms = -1.0;
  bool estimate_rgb_rolling_shutter = false;
  double max_rgb_rolling_shutter_ms = 40.0;

  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("detector", detector, "keypoint detector/descriptor on the RGB image");
    v("max_keypoints", max_keypoints, "keypoints per image");
    v("fast_threshold", fast_threshold, "ORB: FAST corner threshold (intensity levels)");
    v("fast_threshold_low", fast_threshold_low,
      "ORB: threshold of a second detection when the first finds fewer than min_keypoints (weak "
      "texture); 0 = no second detection");
    v("min_keypoints", min_keypoints,
      "ORB: fewer keypoints than this trigger the detection at fast_threshold_low");
    v("ratio", ratio, "ratio test threshold (best / second best descriptor distance)");
    v("mutual", mutual, "keep only mutual best matches");
    v("keyframes", keyframes, "match against this many latest keyframes");
    v("search_radius", search_radius,
      "pixels: a keyframe feature is compared only with features this close to where the "
      "motion-model prediction puts it (binary descriptors; exhaustive after a LOST frame); 0 = "
      "compare all pairs");
    v("min_matches", min_matches, "anchor term used only with at least this many RANSAC inliers");
    v("ransac_threshold", ransac_threshold, "RANSAC inlier distance for 3D-3D pairs (m)");
    v("ransac_iterations", ransac_iterations, "RANSAC hypotheses (3-point rigid fits)");
    v("fixed_alpha", fixed_alpha, "> 0: fixed anchor weight instead of the adaptive alpha");
    v("alpha_min", alpha_min, "lower clip of the adaptive alpha");
    v("alpha_max", alpha_max, "upper clip of the adaptive alpha");
    v("alpha_scale", alpha_scale,
      "factor on the adaptive alpha after its clip (1 = the paper's; the sensitivity sweep "
      "varies it)");
    v("min_depth", min_depth, "keypoints need depth above this (m)");
    v("max_depth", max_depth, "keypoints need depth below this (m)");
    v("depth_noise_px", depth_noise_px,
      "> 0: weight anchors by the structured-light depth-noise model with this disparity std "
      "(px); 0 = isotropic weights (the paper's term)");
    v("keypoint_noise_px", keypoint_noise_px, "keypoint localisation std (px) of the noise model");
    v("keypoint_noise_scale_power", keypoint_noise_scale_power,
      "noise model: the keypoint std is keypoint_noise_px x (its pyramid scale)^this (ORB: 1.2 "
      "per level); 0 = the same for every level");
    v("baseline", baseline,
      "baseline (m) of the noise model; 0 = the rig's (7.5 cm for RGB-D sequences without IR)");
    v("rgb_time_offset_ms", rgb_time_offset_ms,
      "colour exposure time minus depth time (ms): keypoint rays are rotated back to the depth "
      "instant with the motion model (the start value when estimated)");
    v("estimate_rgb_time_offset", estimate_rgb_time_offset,
      "estimate the colour-depth time offset on line from the anchors of accepted frames");
    v("rgb_rolling_shutter_ms", rgb_rolling_shutter_ms,
      "colour camera row readout time, first to last row (ms; 0 = global shutter, -1 = the "
      "sequence's; the start value when estimated)");
    v("estimate_rgb_rolling_shutter", estimate_rgb_rolling_shutter,
      "estimate the colour readout time on line from the anchors (with the time offset)");
    v("max_rgb_rolling_shutter_ms", max_rgb_rolling_shutter_ms,
      "bound on the estimated colour readout time (ms)");
    v("max_rgb_time_offset_ms", max_rgb_time_offset_ms,
      "bound on the estimated colour-depth time offset (ms)");
  }
};

struct KeyframeOptions {
  double overlap_threshold = 0.8;
  int mapping_interval = 10;
  int window = 30;

  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("overlap_threshold", overlap_threshold,
      "tracking keyframe when the fraction of source points with a map neighbour (fine gate) is "
      "below this");
    v("mapping_interval", mapping_interval, "mapping keyframe every n frames");
    v("window", window, "the tracking target holds the Gaussians of the latest n keyframes");
  }
};

struct TrackingOptions {
  bool anchors = true;
  bool constant_velocity = true;
  double min_inlier_ratio = 0.3;
  int min_source_points = 100;
  // A frame moves at most ~3.3 cm at the hand-held tier's 1 m/s; the largest correction a good
  // alignment applied was 3.3 cm on 7-Scenes and 2.6-6.8 cm on the hand-held tier (300 frames),
  // while 0.3 accepted a 29 cm slide along a glossy wall (room0, 150 frames: 7.51 -> 0.77 cm).
  double max_correction_m = 0.15;
  double max_correction_deg = 20.0;
  // A frame is reported as a weak view when depth alone leaves a direction nearly unobserved
  // (GicpResult::geo_weakest_ratio below this) and no anchor term constrained it: its pose is
  // kept, but may drift in that direction. 0 = never. Measured on office0 (848x480): a wall with a
  // strip of floor gives 0.0014 with exact depth and 0.0023-0.0026 with SGM depth (noise thickens
  // the planes' covariances); most views with depth structure 0.01-0.3; the tests' box room down
  // to 0.0035. The margin is thin: this is a report, it does not change the pose.
  double weak_view_ratio = 0.003;
  // Re-tracking without the anchors after they pulled the pose too far, and ending a loss from
  // the prediction (not a re-localisation), accept a pose only when its overlap with the map
  // (inlier ratio) is at least this share of the last accepted frame's.
  // A camera that jumped 0.5 m (frames dropped) was taken to a wrong surface at 0.32 and 0.49
  // overlap after 0.85 and 0.94 (hand-held office3, office0); no benchmark sequence re-tracks
  // this way otherwise.
  double fallback_overlap_share = 0.8;
  // What a frame whose image equals the last frame's gets (a driver that had no new image sent the
  // last one again; TrackingResult::repeated reports it either way). On 7-Scenes redkitchen the
  // depth stream stalls every 4-6 frames from frame 222 on (91 of 1000 frames), and kHold makes
  // those frames' depth agree with the last (10 of the 12 frame pairs where the estimate
  // disagreed far more than the reference, `eval consistency`) but the frames after them worse:
  // ATE se3 3.32 against 3.22 cm alone, 2.91 against 2.86 cm with the backend. So kTrack.
  RepeatHandling repeated_images = RepeatHandling::kTrack;

  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("anchors", anchors, "use the sparse visual anchor term (false: GICP only)");
    v("constant_velocity", constant_velocity, "initial guess from a constant-velocity model");
    v("min_inlier_ratio", min_inlier_ratio,
      "LOST when fewer source points than this fraction have a map neighbour at the fine gate");
    v("min_source_points", min_source_points, "LOST when the frame has fewer valid points");
    v("max_correction_m", max_correction_m,
      "LOST when the alignment moved farther than this from the prediction (m)");
    v("max_correction_deg", max_correction_deg,
      "LOST when the alignment rotated more than this from the prediction (deg)");
    v("weak_view_ratio", weak_view_ratio,
      "report a frame as a weak view when the dense term's weakest scaled eigenvalue is below "
      "this fraction of its largest and no anchors constrained it (0 = never)");
    v("repeated_images", repeated_images,
      "an image equal to the last frame's: track (as any frame) | hold (a repeated depth image "
      "gets the last pose, a repeated colour image no anchors); reported either way");
    v("fallback_overlap_share", fallback_overlap_share,
      "re-tracking without the anchors, and ending a loss from the prediction, need this share of "
      "the last tracked frame's overlap with the map");
  }
};

// Re-localisation against earlier keyframes (a blackout, a covered lens, frames dropped by the
// sensor): the current keypoints are matched exhaustively against the keyframes of a longer
// history than the anchors', the candidates with the most matches are verified together by 3D-3D
// RANSAC, and a pose with enough inliers starts the alignment. Such a pose is independent of the
// motion model, so it may lie farther from the last pose than a frame's motion bound: it is tried
// after a LOST frame, and when the alignment from the prediction proposed a correction too large
// (the camera jumped), before the alignments that drop the anchors.
struct RelocalizeOptions {
  int keyframes = 100;  // ~1000 frames at a keyframe per 10; ~13 MB of ORB features
  int candidates = 4;
  // Chance matches rarely pass a 5 cm 3D-3D RANSAC in numbers, and the dense alignment from the
  // pose must agree as well. A 1 s jump on the hand-held tier (office0) had 24 inliers, and its
  // pose was right to 1.4 cm.
  int min_inliers = 20;
  int ransac_iterations = 512;
  // A frame after up to this many LOST frames may still be aligned from the motion model's
  // prediction (a short dropout: the bound grows with each frame lost); after more, only a
  // re-localised pose ends the loss. On the hand-held tier a 1 s blackout ended in a 0.67 m
  // wrong pose from the prediction (room1) before this rule.
  int max_predicted_frames = 3;

  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("keyframes", keyframes,
      "keyframes whose features are kept to re-localise against (0 = off: after a LOST frame only "
      "the anchors' latest keyframes are matched, and a jump stays LOST)");
    v("candidates", candidates,
      "keyframes with the most descriptor matches verified together by RANSAC");
    v("min_inliers", min_inliers,
      "RANSAC inliers a re-localised pose needs (it may lie beyond the motion bound)");
    v("ransac_iterations", ransac_iterations, "RANSAC hypotheses of a re-localisation");
    v("max_predicted_frames", max_predicted_frames,
      "after more LOST frames than this only a re-localised pose ends the loss (with anchors)");
  }
};

// Everything the tracker needs, in one place.
struct TrackerConfig {
  TrackingOptions tracking;
  SourceOptions source;
  DepthMapOptions map;
  GicpOptions gicp;
  AnchorOptions anchor;
  KeyframeOptions keyframes;
  RelocalizeOptions relocalize;
  void Validate() const;
};

}  // namespace nsl::tracking
