#include "nslslam/tracking/tracker.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "nslslam/core/error.h"
#include "nslslam/core/log.h"
#include "nslslam/core/timer.h"

namespace nsl::tracking {

void AnchorOptions::Validate() const {
  Require(max_keypoints >= 10 && max_keypoints <= 100000, "max_keypoints must be in [10, 100000]");
  Require(fast_threshold >= 1 && fast_threshold <= 255, "fast_threshold must be in [1, 255]");
  Require(fast_threshold_low >= 0 && fast_threshold_low <= fast_threshold,
          "fast_threshold_low must be in [0, fast_threshold]");
  Require(min_keypoints >= 0 && min_keypoints <= max_keypoints,
          "min_keypoints must be in [0, max_keypoints]");
  Require(ratio > 0 && ratio <= 1, "ratio must be in (0, 1]");
  Require(keyframes >= 1 && keyframes <= 30, "keyframes must be in [1, 30]");
  Require(std::isfinite(search_radius) && search_radius >= 0, "search_radius must be >= 0 pixels");
  Require(min_matches >= 3, "min_matches must be at least 3");
  Require(ransac_threshold > 0, "ransac_threshold must be positive");
  Require(ransac_iterations >= 1, "ransac_iterations must be at least 1");
  Require(fixed_alpha >= 0, "fixed_alpha must be >= 0 (0 = adaptive)");
  Require(alpha_min > 0 && alpha_max >= alpha_min, "alpha_max must be >= alpha_min > 0");
  Require(std::isfinite(alpha_scale) && alpha_scale > 0, "alpha_scale must be positive, got ",
          alpha_scale);
  Require(min_depth >= 0 && max_depth > min_depth, "max_depth must exceed min_depth");
  Require(depth_noise_px >= 0, "depth_noise_px must be >= 0");
  Require(keypoint_noise_px > 0, "keypoint_noise_px must be positive");
  Require(std::isfinite(keypoint_noise_scale_power) && keypoint_noise_scale_power >= 0 &&
              keypoint_noise_scale_power <= 4,
          "keypoint_noise_scale_power must be in [0, 4], got ", keypoint_noise_scale_power);
  Require(baseline >= 0, "baseline must be >= 0");
  Require(std::isfinite(max_rgb_time_offset_ms) && max_rgb_time_offset_ms >= 0 &&
              max_rgb_time_offset_ms <= 1000,
          "max_rgb_time_offset_ms must be in [0, 1000], got ", max_rgb_time_offset_ms);
  Require(std::isfinite(max_rgb_rolling_shutter_ms) && max_rgb_rolling_shutter_ms >= 0 &&
              max_rgb_rolling_shutter_ms <= 100,
          "max_rgb_rolling_shutter_ms must be in [0, 100], got ", max_rgb_rolling_shutter_ms);
  Require(rgb_rolling_shutter_ms == -1 ||
              (std::isfinite(rgb_rolling_shutter_ms) && rgb_rolling_shutter_ms >= 0 &&
               rgb_rolling_shutter_ms <= 100),
          "rgb_rolling_shutter_ms must be -1 (the sequence's) or in [0, 100], got ",
          rgb_rolling_shutter_ms);
  Require(
      std::isfinite(rgb_time_offset_ms) && std::abs(rgb_time_offset_ms) <= max_rgb_time_offset_ms,
      "rgb_time_offset_ms must be finite and within +-max_rgb_time_offset_ms, got ",
      rgb_time_offset_ms);
}

void KeyframeOptions::Validate() const {
  Require(overlap_threshold >= 0 && overlap_threshold <= 1, "overlap_threshold must be in [0, 1]");
  Require(mapping_interval >= 1, "mapping_interval must be at least 1");
  Require(window >= 1 && window <= 1000, "window must be in [1, 1000]");
}

void TrackingOptions::Validate() const {
  Require(min_inlier_ratio >= 0 && min_inlier_ratio <= 1, "min_inlier_ratio must be in [0, 1]");
  Require(min_source_points >= 10, "min_source_points must be at least 10");
  Require(max_correction_m > 0, "max_correction_m must be positive");
  Require(max_correction_deg > 0, "max_correction_deg must be positive");
  Require(std::isfinite(weak_view_ratio) && weak_view_ratio >= 0 && weak_view_ratio < 1,
          "weak_view_ratio must be in [0, 1), got ", weak_view_ratio);
  Require(std::isfinite(fallback_overlap_share) && fallback_overlap_share >= 0 &&
              fallback_overlap_share <= 1,
          "fallback_overlap_share must be in [0, 1], got ", fallback_overlap_share);
}

void RelocalizeOptions::Validate() const {
  Require(keyframes >= 0 && keyframes <= 10000, "keyframes must be in [0, 10000], got ", keyframes);
  Require(candidates >= 1 && candidates <= 50, "candidates must be in [1, 50], got ", candidates);
  Require(min_inliers >= 6, "min_inliers must be at least 6, got ", min_inliers);
  Require(ransac_iterations >= 1 && ransac_iterations <= 100000,
          "ransac_iterations must be in [1, 100000], got ", ransac_iterations);
  Require(max_predicted_frames >= 0, "max_predicted_frames must be >= 0, got ",
          max_predicted_frames);
}

void TrackerConfig::Validate() const {
  WithPrefix("tracking", [&] { tracking.Validate(); });
  WithPrefix("source", [&] { source.Validate(); });
  WithPrefix("map", [&] { map.Validate(); });
  WithPrefix("gicp", [&] { gicp.Validate(); });
  WithPrefix("anchor", [&] { anchor.Validate(); });
  WithPrefix("keyframes", [&] { keyframes.Validate(); });
  WithPrefix("relocalize", [&] { relocalize.Validate(); });
}

Tracker::Tracker(const PinholeCamera& camera, const TrackerConfig& config, const Map& map,
                 ThreadPool& pool, const SE3& initial_pose)
    : camera_(camera), config_(config), map_(map), pool_(pool), initial_pose_(initial_pose) {
  camera_.Validate("tracking camera");
  config_.Validate();
  // The pipeline sets the rig's baseline; a Tracker used without one takes a Kinect-like 7.5 cm.
  if (config_.anchor.baseline == 0) config_.anchor.baseline = 0.075;
  Require(initial_pose.AllFinite(), "tracking: initial pose is not finite");
  if (config_.tracking.anchors) extractor_ = std::make_unique<FeatureExtractor>(config_.anchor);
  rgb_time_offset_ = config_.anchor.rgb_time_offset_ms * 1e-3;
  rgb_readout_ = std::max(0.0, config_.anchor.rgb_rolling_shutter_ms) * 1e-3;
}

Tracker::~Tracker() = default;

std::vector<size_t> Tracker::AnchorKeyframes() const {
  std::vector<size_t> out;
  const size_t n = keyframe_features_.size();
  const size_t count = std::min(n, static_cast<size_t>(config_.anchor.keyframes));
  for (size_t k = n - count; k < n; ++k) out.push_back(k);
  return out;
}

std::vector<Anchor> Tracker::MakeAnchors(const FeatureSet& cur, const SE3* predicted,
                                         const std::vector<size_t>& keyframes, int min_inliers,
                                         int ransac_iterations, int* candidates,
                                         RansacResult* ransac,
                                         std::vector<AnchorSource>* sources) const {
  std::vector<Vec3> a, b;
  std::vector<AnchorSource> from;
  std::vector<double> c;
  std::vector<Mat3> cov_b;      // world-frame covariance of b (noise model on)
  std::vector<double> scale_a;  // pyramid scale of a's keypoint
  const AnchorOptions& o = config_.anchor;
  // The depth-noise model: covariance of a keypoint's 3D point p (camera frame), in the world.
  const double f = camera_.fx;
  auto PointCovariance = [&](const Vec3& p, const SE3& world_from_cam, double scale) {
    const double z = std::max(p.z(), 1e-3);
    const double sl = z * o.keypoint_noise_px * std::pow(scale, o.keypoint_noise_scale_power) / f;
    const double sz = z * z * o.depth_noise_px / (f * o.baseline);
    const Vec3 ray = p.normalized();
    const Mat3 cov = sl * sl * Mat3::Identity() + (sz * sz - sl * sl) * ray * ray.transpose();
    const Mat3 R = world_from_cam.Rotation();
    return Mat3(R * cov * R.transpose());
  };
  const bool guided = predicted != nullptr && o.search_radius > 0 && cur.binary;
  std::vector<Eigen::Vector2f> where;
  for (size_t kfi : keyframes) {
    const KeyframeFeatures& kf = keyframe_features_[kfi];
    std::vector<FeatureMatch> matches;
    if (guided) {
      // Where the prediction puts each keyframe feature in the current image.
      const SE3 cur_from_kf = predicted->Inverse() * kf.world_from_cam;
      where.assign(kf.features.size(), Eigen::Vector2f::Constant(NAN));
      for (size_t j = 0; j < kf.features.size(); ++j) {
        const Vec3 p = cur_from_kf * kf.features.points[j].cast<double>();
        if (p.z() > 1e-3) where[j] = camera_.Project(p).cast<float>();
      }
      matches = MatchFeaturesGuided(cur, kf.features, where, o.search_radius, o.ratio, o.mutual);
    } else {
      matches = MatchFeatures(cur, kf.features, o.ratio, o.mutual, &pool_);
    }
    for (const FeatureMatch& m : matches) {
      a.push_back(cur.points[static_cast<size_t>(m.query)].cast<double>());
      from.push_back({m.query, static_cast<int>(kfi), m.train});
      const Vec3 b_cam = kf.features.points[static_cast<size_t>(m.train)].cast<double>();
      b.push_back(kf.world_from_cam * b_cam);
      c.push_back(m.confidence);
      if (o.depth_noise_px > 0) {
        const size_t qi = static_cast<size_t>(m.query), ti = static_cast<size_t>(m.train);
        cov_b.push_back(
            PointCovariance(b_cam, kf.world_from_cam,
                            ti < kf.features.scales.size() ? kf.features.scales[ti] : 1.0));
        scale_a.push_back(qi < cur.scales.size() ? cur.scales[qi] : 1.0);
      }
    }
  }
  *candidates = static_cast<int>(a.size());
  std::vector<Anchor> out;
  if (static_cast<int>(a.size()) < min_inliers) return out;
  *ransac = RansacRigid(a, b, config_.anchor.ransac_threshold, ransac_iterations,
                        static_cast<uint64_t>(frames_));
  if (!ransac->ok || static_cast<int>(ransac->inliers.size()) < min_inliers) return out;
  // The current frame's points are rotated into the world with the prediction (or the RANSAC
  // pose after a LOST frame): close enough for a weight.
  const SE3 cur_pose = predicted != nullptr ? *predicted : ransac->b_from_a;
  for (int i : ransac->inliers) {
    const size_t k = static_cast<size_t>(i);
    Anchor an{a[k], b[k], c[k]};
    if (o.depth_noise_px > 0) {
      const Mat3 cov = PointCovariance(a[k], cur_pose, scale_a[k]) + cov_b[k];
      // Normalised so that a lateral-only anchor at 1 m weighs about 1 (alpha rescales anyway).
      const double s1 = o.keypoint_noise_px / f;
      an.info = cov.inverse() * (2.0 * s1 * s1);
      an.has_info = an.info.allFinite();
      if (!an.has_info) an.info = Mat3::Identity();
    }
    out.push_back(an);
    sources->push_back(from[k]);
  }
  return out;
}

// The frame's way through tracking, as the paper's Sec. 3.3 reads: predict the pose, prepare the
// source cloud (and the map's target), match the anchors, align, judge the alignment, and on
// acceptance pick the keyframe and update the motion model.
TrackingResult Tracker::Track(const TrackingInput& in) {
  const Stopwatch total;
  Require(in.depth != nullptr, "tracking: frame ", in.frame, " has no depth");
  TrackingResult r;
  r.frame = in.frame;
  ++frames_;
  timestamp_ = in.timestamp;
  r.predicted = Predict();
  r.relocalized = Relocalizing();

  r.repeated = RepeatOfLastImages(in);
  const bool hold = config_.tracking.repeated_images == RepeatHandling::kHold;
  if (hold && r.repeated == RepeatedImage::kDepth && have_last_ && !Relocalizing()) {
    RepeatLastPose(&r);
    r.ms.total = total.Ms();
    return r;
  }
  const std::shared_ptr<const MapSnapshot> snap = map_.Snapshot();
  PreparedFrame frame = PrepareFrame(in, snap, &r);
  const int min_points = config_.tracking.min_source_points;
  if (r.source_points < min_points) {
    Lose(LostReason::kTooFewDepthPoints,
         Str("only ", r.source_points, " valid depth points (< ", min_points, ")"), &r);
  } else if (snap->gaussians.size() == 0) {
    Initialize(frame, &r);  // the first usable frame defines the map
  } else {
    AnchorMatch anchors = MatchAnchors(frame, &r);
    const Stopwatch align;
    // After a LOST frame, re-localise from the anchors' RANSAC pose when there is one, and against
    // the earlier keyframes when the latest ones do not support a pose.
    if (Relocalizing()) {
      if (static_cast<int>(anchors.anchors.size()) >= config_.relocalize.min_inliers) {
        anchors.relocalization = CanRelocalize();
      } else {
        const Stopwatch t;
        anchors.relocalization_tried = true;
        if (std::optional<AnchorMatch> found = Relocalize(frame)) anchors = std::move(*found);
        r.ms.anchors += t.Ms();
      }
    }
    const SE3 start =
        Relocalizing() && !anchors.anchors.empty() ? anchors.ransac.b_from_a : r.predicted;
    std::string detail;
    LostReason verdict = LostReason::kNone;
    if (LongLoss() && !anchors.relocalization) {
      // After a long loss the prediction carries no information: only evidence ends it.
      verdict = LostReason::kNotRelocalized;
      detail = Str("lost for ", lost_streak_, " frames and not re-localised (",
                   anchors.anchors.size(), " RANSAC inliers against the keyframes, fewer than ",
                   config_.relocalize.min_inliers, ")");
    } else {
      r.alignment = Align(frame, anchors, start, /*use_anchors=*/true);
      verdict = Judge(r.alignment, start, &detail, anchors.relocalization);
      // Ending a loss from the prediction needs the overlap a tracked frame has: after a jump the
      // prediction's neighbourhood holds a wrong surface that fits barely.
      if (verdict == LostReason::kNone && Relocalizing() && !anchors.relocalization &&
          !OverlapsLikeATrackedFrame(r.alignment, "re-localising from the prediction", &detail))
        verdict = LostReason::kLowInlierRatio;
    }
    if (verdict == LostReason::kCorrectionTooLarge)
      verdict = Retrack(frame, anchors, start, &r, &detail);
    r.ms.align = align.Ms();
    if (verdict != LostReason::kNone) {
      Lose(verdict, std::move(detail), &r);
    } else {
      EstimateRgbTimeOffset(frame, anchors, start, r.alignment.world_from_source);
      Accept(frame, &r);
    }
  }
  r.ms.total = total.Ms();
  return r;
}

SE3 Tracker::Predict() const {
  if (!have_last_) return initial_pose_;
  return config_.tracking.constant_velocity && have_velocity_ ? last_pose_ * velocity_ : last_pose_;
}

Tracker::PreparedFrame Tracker::PrepareFrame(const TrackingInput& in,
                                             const std::shared_ptr<const MapSnapshot>& snap,
                                             TrackingResult* r) {
  // Keypoint extraction (single-threaded in OpenCV) and the source and target preparation are
  // independent: with two or more threads they run side by side, the preparation on one thread
  // (its results do not depend on the thread count), so the second core is not idle during
  // extraction.
  PreparedFrame f;
  f.anchors_on = config_.tracking.anchors && in.rgb != nullptr && extractor_ &&
                 !(r->repeated == RepeatedImage::kRgb &&
                   config_.tracking.repeated_images == RepeatHandling::kHold);
  r->rgb_time_offset_ms = rgb_time_offset_ * 1e3;
  f.twist = Twist();
  // cam_t_from_cam_{t + offset}: the motion model's motion over the offset.
  if (f.twist) f.depth_from_rgb = SE3::Exp(rgb_time_offset_ * *f.twist);
  const double seconds = timestamp_ - last_timestamp_;
  if (f.twist && rgb_time_offset_ != 0 && seconds > 0 && std::isfinite(seconds))
    f.exposure = AnchorExposure{last_pose_, rgb_time_offset_ / seconds, f.depth_from_rgb.Inverse()};
  f.shutter = RollingShutter{rgb_readout_, f.twist};
  r->rgb_shutter = f.shutter;
  auto extract = [&] {
    const Stopwatch t;
    if (f.anchors_on)
      f.features = extractor_->Extract(*in.rgb, *in.depth, camera_, f.depth_from_rgb, f.shutter);
    r->ms.anchors = t.Ms();
  };
  auto prepare = [&](ThreadPool* pool) {
    Stopwatch t;
    f.source = PrepareDepthCloud(*in.depth, nullptr, camera_, config_.source, pool);
    SetDepthNoiseWeights(config_.gicp, f.source);
    r->ms.source = t.Ms();
    t.Restart();
    if (!target_ || target_->version() != snap->version)
      target_ = std::make_unique<PreparedTarget>(snap, config_.gicp.Gates(true), pool);
    r->ms.target = t.Ms();
  };
  if (f.anchors_on && pool_.size() > 1) {
    pool_.ParallelFor(2, [&](size_t b, size_t e) {
      for (size_t j = b; j < e; ++j) {
        if (j == 0)
          extract();
        else
          prepare(nullptr);
      }
    });
  } else {
    prepare(&pool_);
    extract();
  }
  r->source_points = static_cast<int>(f.source.size());
  r->map_version = snap->version;
  return f;
}

void Tracker::Initialize(PreparedFrame& frame, TrackingResult* r) {
  r->status = TrackingStatus::kInitialized;
  r->alignment.converged = true;
  r->alignment.inlier_ratio = 1.0;
  r->world_from_cam = r->predicted;
  r->keyframe = KeyframeKind::kFirst;
  RememberKeyframe(r->frame, r->predicted, frame);
  last_pose_ = r->predicted;
  last_timestamp_ = timestamp_;
  have_last_ = true;
  lost_streak_ = 0;
  last_mapping_keyframe_ = r->frame;
}

Tracker::AnchorMatch Tracker::MatchAnchors(const PreparedFrame& frame, TrackingResult* r) const {
  const Stopwatch t;
  AnchorMatch m;
  if (frame.anchors_on && !keyframe_features_.empty())
    m.anchors =
        MakeAnchors(frame.features, Relocalizing() ? nullptr : &r->predicted, AnchorKeyframes(),
                    config_.anchor.min_matches, config_.anchor.ransac_iterations,
                    &r->anchor_candidates, &m.ransac, &m.sources);
  r->ms.anchors += t.Ms();
  return m;
}

std::optional<Tracker::AnchorMatch> Tracker::Relocalize(const PreparedFrame& frame) const {
  const RelocalizeOptions& o = config_.relocalize;
  if (o.keyframes == 0 || !frame.anchors_on || keyframe_features_.empty()) return std::nullopt;
  // Rank the keyframes by their exhaustive descriptor matches; verify the best together (their
  // points are all in the world frame, so keyframes that see the same place support one pose).
  std::vector<std::pair<size_t, size_t>> ranked;  // (matches, keyframe)
  for (size_t k = 0; k < keyframe_features_.size(); ++k) {
    const size_t matches = MatchFeatures(frame.features, keyframe_features_[k].features,
                                         config_.anchor.ratio, config_.anchor.mutual, &pool_)
                               .size();
    if (static_cast<int>(matches) >= o.min_inliers / 2) ranked.emplace_back(matches, k);
  }
  std::sort(ranked.begin(), ranked.end(), std::greater<>());
  if (ranked.size() > static_cast<size_t>(o.candidates)) ranked.resize(o.candidates);
  std::vector<size_t> candidates;
  for (const auto& [matches, k] : ranked) candidates.push_back(k);
  std::sort(candidates.begin(), candidates.end());
  if (candidates.empty()) return std::nullopt;
  AnchorMatch m;
  int matches = 0;
  m.anchors = MakeAnchors(frame.features, nullptr, candidates, o.min_inliers, o.ransac_iterations,
                          &matches, &m.ransac, &m.sources);
  log::Debug("tracking: re-localisation against ", candidates.size(), " of ",
             keyframe_features_.size(), " keyframes (best ", ranked.front().first,
             " matches): ", matches, " matches, ", m.ransac.inliers.size(), " RANSAC inliers");
  if (m.anchors.empty()) return std::nullopt;
  m.relocalization = true;
  return m;
}

GicpResult Tracker::Align(const PreparedFrame& frame, const AnchorMatch& m, const SE3& init,
                          bool use_anchors) const {
  AlignOptions ao;
  ao.gates = config_.gicp.Gates(Relocalizing());
  ao.use_anchors = use_anchors && !m.anchors.empty();
  ao.fixed_alpha = config_.anchor.fixed_alpha;
  ao.alpha_min = config_.anchor.alpha_min;
  ao.alpha_max = config_.anchor.alpha_max;
  ao.alpha_scale = config_.anchor.alpha_scale;
  ao.exposure = frame.exposure;
  return AlignGicp(frame.source, *target_, m.anchors, init, config_.gicp, ao, &pool_);
}

LostReason Tracker::Retrack(const PreparedFrame& frame, const AnchorMatch& anchors,
                            const SE3& first_start, TrackingResult* r, std::string* detail) {
  // A correction too large for the motion model has two usual causes: the constant-velocity
  // guess overshot or missed (the camera stopped, turned back or turned fast) or wrong anchors
  // pulled the pose. Try the alternatives in turn (the last pose, the anchors' RANSAC pose, then
  // the dense term alone); the first one the data supports, judged against its own start, is kept.
  struct Attempt {
    const char* name;
    SE3 start;
    bool use_anchors;
    bool relocalize = false;  // start from Relocalize's pose with its anchors (found on demand)
  };
  const bool had_anchors = !anchors.anchors.empty();
  std::vector<Attempt> attempts = {{"the last pose", last_pose_, true}};
  // The anchors' own RANSAC pose: a start that does not depend on the motion model (a fast turn
  // the prediction missed), when it lies within a frame's bound of the last pose (a RANSAC pose
  // farther than the camera can move is not evidence of motion).
  if (had_anchors && anchors.ransac.ok &&
      WithinCorrectionBound(last_pose_, anchors.ransac.b_from_a))
    attempts.push_back({"the anchors' RANSAC pose", anchors.ransac.b_from_a, true});
  // The camera may have jumped (frames dropped, a moved sensor): a pose the earlier keyframes
  // support, before the anchors are given up (they would otherwise be outvoted by a dense
  // alignment that found a wrong surface within the bound).
  if (frame.anchors_on && !anchors.relocalization && !anchors.relocalization_tried)
    attempts.push_back({"a re-localisation against earlier keyframes", SE3(), true, true});
  if (had_anchors) {
    attempts.push_back({"the prediction without anchors", r->predicted, false});
    attempts.push_back({"the last pose without anchors", last_pose_, false});
  }
  for (const Attempt& a : attempts) {
    const AnchorMatch* terms = &anchors;
    std::optional<AnchorMatch> found;
    SE3 start = a.start;
    if (a.relocalize) {
      const Stopwatch t;
      found = Relocalize(frame);
      r->ms.anchors += t.Ms();
      if (!found) continue;
      terms = &*found;
      start = found->ransac.b_from_a;
    }
    // The alignment is deterministic: the first one again (from the last pose when it is the
    // prediction, with no velocity or after a LOST frame) would give its verdict again.
    const bool same_terms = !a.relocalize && (a.use_anchors && had_anchors) == had_anchors;
    if (same_terms && start.Matrix() == first_start.Matrix()) continue;
    GicpResult g = Align(frame, *terms, start, a.use_anchors);
    std::string why;
    if (Judge(g, start, &why, a.relocalize) != LostReason::kNone) continue;
    // Dropping anchors that disagreed is right when they were wrong (the dense term then fits as
    // well as before), not when the camera jumped (it fits a wrong surface, barely).
    if (had_anchors && !a.use_anchors && !OverlapsLikeATrackedFrame(g, a.name, &why)) {
      *detail += "; " + why;
      continue;
    }
    r->alignment = std::move(g);
    r->retracked = a.name;
    r->relocalized = r->relocalized || a.relocalize;
    return LostReason::kNone;
  }
  *detail += "; re-tracking from the last pose";
  if (had_anchors) *detail += " and without anchors";
  *detail += " did not help";
  return LostReason::kCorrectionTooLarge;
}

LostReason Tracker::Judge(const GicpResult& g, const SE3& start, std::string* detail,
                          bool relocalized_start) const {
  if (!g.world_from_source.AllFinite()) {
    *detail = "non-finite pose";
    return LostReason::kNonFinitePose;
  }
  if (g.correspondences < config_.gicp.min_correspondences) {
    *detail = Str("only ", g.correspondences, " correspondences (< ",
                  config_.gicp.min_correspondences, ")");
    return LostReason::kTooFewCorrespondences;
  }
  if (g.inlier_ratio < config_.tracking.min_inlier_ratio) {
    *detail = Str("inlier ratio ", g.inlier_ratio, " < ", config_.tracking.min_inlier_ratio);
    return LostReason::kLowInlierRatio;
  }
  // A correction the start cannot explain is not trusted. A re-localised start measured this
  // frame: its bound does not grow with the frames lost.
  if (!WithinCorrectionBound(start, g.world_from_source, detail, "correction from the start",
                             /*aged=*/!relocalized_start))
    return LostReason::kCorrectionTooLarge;
  // Nor a pose farther from the last one than the camera moves in a frame: a start that is itself
  // far off (a motion model fed by a sliding pose) would otherwise carry every pose after it away.
  // A re-localised start is evidence of its own: the camera may have jumped from the last pose.
  if (have_last_ && !relocalized_start &&
      !WithinCorrectionBound(last_pose_, g.world_from_source, detail, "motion from the last pose"))
    return LostReason::kCorrectionTooLarge;
  return LostReason::kNone;
}

bool Tracker::OverlapsLikeATrackedFrame(const GicpResult& g, const char* what,
                                        std::string* detail) const {
  const double share = config_.tracking.fallback_overlap_share;
  const double overlap = share * last_inlier_ratio_;
  if (g.inlier_ratio >= overlap) return true;
  *detail = Str(what, ": overlap ", g.inlier_ratio, " < ", overlap, " (", share,
                " of the last tracked frame's)");
  return false;
}

bool Tracker::WithinCorrectionBound(const SE3& from, const SE3& to, std::string* detail,
                                    const char* what, bool aged) const {
  // After LOST frames the camera may have moved for as many frames without a measurement: the
  // bound grows with them.
  const SE3 correction = from.Inverse() * to;
  const double scale = aged ? 1.0 + lost_streak_ : 1.0;
  const double max_m = scale * config_.tracking.max_correction_m;
  const double max_deg = std::min(180.0, scale * config_.tracking.max_correction_deg);
  const bool ok = correction.Within(max_m, max_deg);
  if (!ok && detail)
    *detail = Str(what, " too large (", correction.TranslationNorm(), " m, ", correction.AngleDeg(),
                  " deg; at most ", max_m, " m, ", max_deg, " deg)");
  return ok;
}

void Tracker::Lose(LostReason reason, std::string detail, TrackingResult* r) {
  // The pose is the prediction; it is never a keyframe; the next frame re-localises.
  r->status = TrackingStatus::kLost;
  r->lost_reason = reason;
  r->lost_detail = std::move(detail);
  r->world_from_cam = r->predicted;
  last_pose_ = r->predicted;
  last_timestamp_ = timestamp_;
  have_last_ = true;
  ++lost_streak_;
}

RepeatedImage Tracker::RepeatOfLastImages(const TrackingInput& in) {
  // Byte for byte, so that a NaN pixel repeats like any other.
  const auto same = [](const auto& a, const auto& b) {
    return !a.empty() && a.width() == b.width() && a.height() == b.height() &&
           std::memcmp(a.data(), b.data(), a.size() * sizeof(*a.data())) == 0;
  };
  const bool depth = same(last_depth_, *in.depth);
  const bool rgb = in.rgb != nullptr && same(last_rgb_, *in.rgb);
  last_depth_ = *in.depth;
  if (in.rgb != nullptr) last_rgb_ = *in.rgb;
  return depth ? RepeatedImage::kDepth : rgb ? RepeatedImage::kRgb : RepeatedImage::kNone;
}

void Tracker::RepeatLastPose(TrackingResult* r) {
  r->status = TrackingStatus::kOk;
  r->world_from_cam = last_pose_;
  r->alignment.converged = true;
  r->alignment.world_from_source = last_pose_;
  r->alignment.inlier_ratio = last_inlier_ratio_;
  r->map_version = map_.Snapshot()->version;
  r->rgb_time_offset_ms = rgb_time_offset_ * 1e3;
}

void Tracker::Accept(PreparedFrame& frame, TrackingResult* r) {
  const GicpResult& g = r->alignment;
  r->status = TrackingStatus::kOk;
  r->world_from_cam = g.world_from_source;
  r->weak_view = g.anchors_used == 0 && g.geo_weakest_ratio < config_.tracking.weak_view_ratio;
  if (g.inlier_ratio < config_.keyframes.overlap_threshold)
    r->keyframe = KeyframeKind::kTracking;
  else if (r->frame - last_mapping_keyframe_ >= config_.keyframes.mapping_interval)
    r->keyframe = KeyframeKind::kMapping;
  r->depth_from_rgb = frame.exposure ? ExposureAt(r->world_from_cam, frame) : frame.depth_from_rgb;
  if (r->keyframe != KeyframeKind::kNone) {
    last_mapping_keyframe_ = r->frame;
    if (frame.exposure) SettleExposure(r->world_from_cam, r->depth_from_rgb, frame);
    RememberKeyframe(r->frame, r->world_from_cam, frame);
  }
  UpdateMotionModel(*r);
  last_inlier_ratio_ = g.inlier_ratio;
  last_pose_ = r->world_from_cam;
  last_timestamp_ = timestamp_;
  lost_streak_ = 0;
}

void Tracker::CorrectPoses(const SE3& new_world_from_old,
                           const std::vector<KeyframePose>& keyframes) {
  Require(new_world_from_old.AllFinite(), "tracker: the world correction is not finite");
  last_pose_ = new_world_from_old * last_pose_;
  initial_pose_ = new_world_from_old * initial_pose_;
  for (KeyframeFeatures& kf : keyframe_features_)
    for (const KeyframePose& c : keyframes)
      if (c.frame == kf.frame) kf.world_from_cam = c.world_from_cam;
}

SE3 Tracker::ExposureAt(const SE3& world_from_cam, const PreparedFrame& frame) const {
  return world_from_cam.Inverse() * frame.exposure->ExposureAt(world_from_cam);
}

void Tracker::SettleExposure(const SE3& world_from_cam, const SE3& depth_from_rgb,
                             PreparedFrame& frame) const {
  // The keyframe's points are read by later frames as fixed: place them with the motion the
  // accepted pose implies rather than the motion model's guess.
  const AnchorExposure& e = *frame.exposure;
  const Eigen::Matrix4f move = (depth_from_rgb * e.rgb_from_depth).Matrix().cast<float>();
  for (Eigen::Vector3f& p : frame.features.points)
    p = move.topLeftCorner<3, 3>() * p + move.topRightCorner<3, 1>();
  frame.depth_from_rgb = depth_from_rgb;
  frame.twist = Vec6((e.world_from_reference.Inverse() * world_from_cam).Log() /
                     (timestamp_ - last_timestamp_));
}

void Tracker::RememberKeyframe(int frame, const SE3& pose, PreparedFrame& prepared) {
  if (!prepared.anchors_on) return;
  keyframe_features_.push_back(KeyframeFeatures{frame, pose, std::move(prepared.features),
                                                prepared.depth_from_rgb, prepared.twist,
                                                prepared.shutter});
  ForgetOldKeyframes();
}

void Tracker::ForgetOldKeyframes() {
  const int keep = std::max(config_.anchor.keyframes, config_.relocalize.keyframes);
  if (static_cast<int>(keyframe_features_.size()) > keep)
    keyframe_features_.erase(keyframe_features_.begin(), keyframe_features_.end() - keep);
}

void Tracker::AdoptKeyframes(const Tracker& other, const SE3& world_from_other) {
  Require(world_from_other.AllFinite(), "tracker: the adopted map's pose is not finite");
  for (const KeyframeFeatures& kf : other.keyframe_features_) {
    KeyframeFeatures moved = kf;
    moved.world_from_cam = world_from_other * kf.world_from_cam;
    keyframe_features_.push_back(std::move(moved));
  }
  std::stable_sort(
      keyframe_features_.begin(), keyframe_features_.end(),
      [](const KeyframeFeatures& a, const KeyframeFeatures& b) { return a.frame < b.frame; });
  ForgetOldKeyframes();
}

void Tracker::UpdateMotionModel(const TrackingResult& r) {
  if (Relocalizing()) return;  // the motion since the last good pose is unknown
  if (r.relocalized) {
    have_velocity_ = false;  // a jump, not a velocity: the next frame is predicted standing still
    return;
  }
  const bool first_velocity = !have_velocity_;
  if (r.alignment.degenerate_directions > 0 && have_velocity_) {
    // Part of the motion was not observed (it is the prediction itself): do not feed it back
    // as velocity; let the motion model decay towards standing still instead.
    velocity_ = SE3::Exp(0.5 * velocity_.Log());
  } else {
    velocity_ = last_pose_.Inverse() * r.world_from_cam;
  }
  velocity_seconds_ = timestamp_ - last_timestamp_;
  have_velocity_ = true;
  // The first keyframe had no motion model: the motion right after it is the best guess of how
  // its colour exposure moved.
  if (first_velocity && !keyframe_features_.empty() && !keyframe_features_.front().twist)
    keyframe_features_.front().twist = Twist();
}

std::optional<Vec6> Tracker::Twist() const {
  if (!have_velocity_ || Relocalizing() ||
      !(velocity_seconds_ > 0 && std::isfinite(velocity_seconds_)))
    return std::nullopt;
  return Vec6(velocity_.Log() / velocity_seconds_);
}

void Tracker::EstimateRgbTimeOffset(const PreparedFrame& frame, const AnchorMatch& m,
                                    const SE3& start, const SE3& world_from_cam) {
  const double seconds = timestamp_ - last_timestamp_;
  const AnchorOptions& o = config_.anchor;
  // Which of (offset, readout) are estimated.
  const bool free[2] = {o.estimate_rgb_time_offset, o.estimate_rgb_rolling_shutter};
  if ((!free[0] && !free[1]) || m.anchors.empty() || Relocalizing() || !have_last_ ||
      !(seconds > 0 && std::isfinite(seconds)) ||
      frame.features.detected.size() != frame.features.size())
    return;
  // Only rotation tells the offset from noise: a frame turning slower than this says little.
  constexpr double kMinRate = 40.0 * M_PI / 180.0;  // rad/s
  const SE3 motion = last_pose_.Inverse() * world_from_cam;
  if (motion.AngleRad() / seconds < kMinRate) return;
  // The colour camera at the frame's time plus an offset moves along this frame's motion.
  const Vec6 xi = motion.Log() / seconds;
  // Residuals against the depth alone, aligned from the same start: the pose that the anchors
  // helped fit has already absorbed part of their offset (to one frame's anchors an offset
  // looks like a pose error).
  const GicpResult dense = Align(frame, m, start, /*use_anchors=*/false);
  std::string why;
  if (Judge(dense, start, &why) != LostReason::kNone) return;
  const SE3& pose = dense.world_from_source;
  const int height = camera_.height;
  // A keypoint of row y was exposed offset + readout RollingShutterRowShare(y) after the depth.
  auto row_share = [height](float row) { return RollingShutterRowShare(row, height); };
  const Vec2 now(rgb_time_offset_, rgb_readout_);
  auto residual = [&](const AnchorSource& src, const Vec2& x, Vec2* out) {
    const KeyframeFeatures& kf = keyframe_features_[static_cast<size_t>(src.keyframe)];
    if (!kf.twist) return false;  // how its colour exposure moved is unknown
    if (kf.features.detected.size() != kf.features.size()) return false;
    const size_t k = static_cast<size_t>(src.train), q = static_cast<size_t>(src.query);
    // The keyframe's point as seen from the colour camera that exposed its row (fixed: the
    // colour pixel and the range were measured), placed with that camera's pose for (offset,
    // readout).
    const float kf_row = kf.features.detected[k].y();
    const Vec3 in_row = kf.shutter.MiddleFromRow(kf_row, height).Inverse() *
                        (kf.depth_from_rgb.Inverse() * kf.features.points[k].cast<double>());
    const Vec3 world =
        kf.world_from_cam * SE3::Exp((x(0) + x(1) * row_share(kf_row)) * *kf.twist) * in_row;
    // Seen from the camera that exposed the current keypoint's row, at its detected pixel.
    const Eigen::Vector2f& detected = frame.features.detected[q];
    const Vec3 p =
        (pose * SE3::Exp((x(0) + x(1) * row_share(detected.y())) * xi)).Inverse() * world;
    if (!(p.z() > 1e-3)) return false;
    *out = detected.cast<double>() - camera_.Project(p);
    return true;
  };
  constexpr double kStep = 1e-3;     // s, central differences
  constexpr double kHuber = 2.0;     // px
  constexpr double kOutlier = 10.0;  // px: a residual this large is not an offset's doing
  Eigen::Matrix2d information = Eigen::Matrix2d::Zero();
  Vec2 gradient = Vec2::Zero();
  for (const AnchorSource& src : m.sources) {
    Vec2 r0;
    if (!residual(src, now, &r0)) continue;
    const double e = r0.norm();
    if (e > kOutlier) continue;
    Eigen::Matrix2d J = Eigen::Matrix2d::Zero();  // d residual / d (offset, readout)
    bool ok = true;
    for (int j = 0; j < 2 && ok; ++j) {
      if (!free[j]) continue;
      Vec2 rp, rm;
      ok = residual(src, now + kStep * Vec2::Unit(j), &rp) &&
           residual(src, now - kStep * Vec2::Unit(j), &rm);
      J.col(j) = (rp - rm) / (2 * kStep);
    }
    if (!ok) continue;
    const double w = e > kHuber ? kHuber / e : 1.0;
    information += w * J.transpose() * J;
    gradient += w * J.transpose() * r0;
  }
  // A fixed parameter keeps its value: unit information and no gradient in its row.
  for (int j = 0; j < 2; ++j)
    if (!free[j]) {
      information.row(j).setZero();
      information.col(j).setZero();
      information(j, j) = 1.0;
      gradient(j) = 0.0;
    }
  if (!(information.determinant() > 0)) return;
  // This frame's estimate (one Gauss-Newton step: the residuals are nearly linear in both),
  // weighed by its information into the running mean.
  const Vec2 frame_estimate = now - information.ldlt().solve(gradient);
  log::Debug("rgb exposure: frame ", frames_, " rate ", motion.AngleRad() / seconds * 180.0 / M_PI,
             " deg/s, offset ", frame_estimate(0) * 1e3, " ms, readout ", frame_estimate(1) * 1e3,
             " ms");
  exposure_information_ += information;
  exposure_weighted_sum_ += information * frame_estimate;
  // Enough to know a parameter to 2 ms with residuals of 1 px.
  constexpr double kMinInformation = 1.0 / (2e-3 * 2e-3);
  const Vec2 mean = exposure_information_.ldlt().solve(exposure_weighted_sum_);
  if (free[0] && exposure_information_(0, 0) >= kMinInformation) {
    const double bound = o.max_rgb_time_offset_ms * 1e-3;
    rgb_time_offset_ = std::clamp(mean(0), -bound, bound);
  }
  if (free[1] && exposure_information_(1, 1) >= kMinInformation)
    rgb_readout_ = std::clamp(mean(1), 0.0, o.max_rgb_rolling_shutter_ms * 1e-3);
}

}  // namespace nsl::tracking
