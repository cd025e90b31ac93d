#include "nslslam/tracking/tracker.h"

#include <chrono>
#include <cmath>

#include "nslslam/core/error.h"
#include "nslslam/core/log.h"

namespace nsl::tracking {
namespace {

using Clock = std::chrono::steady_clock;
double Ms(Clock::time_point since) {
  return std::chrono::duration<double, std::milli>(Clock::now() - since).count();
}

}  // namespace

const char* ToString(TrackingStatus s) {
  switch (s) {
    case TrackingStatus::kInitialized:
      return "initialized";
    case TrackingStatus::kOk:
      return "ok";
    case TrackingStatus::kLost:
      return "lost";
  }
  return "?";
}

const char* ToString(KeyframeKind k) {
  switch (k) {
    case KeyframeKind::kNone:
      return "none";
    case KeyframeKind::kFirst:
      return "first";
    case KeyframeKind::kTracking:
      return "tracking";
    case KeyframeKind::kMapping:
      return "mapping";
  }
  return "?";
}

void AnchorOptions::Validate() const {
  Require(detector == "orb" || detector == "akaze" || detector == "sift",
          "tracking.anchor.detector must be orb, akaze or sift, got '", detector, "'");
  Require(max_keypoints >= 10 && max_keypoints <= 100000,
          "tracking.anchor.max_keypoints must be in [10, 100000]");
  Require(fast_threshold >= 1 && fast_threshold <= 255,
          "tracking.anchor.fast_threshold must be in [1, 255]");
  Require(fast_threshold_low >= 0 && fast_threshold_low <= fast_threshold,
          "tracking.anchor.fast_threshold_low must be in [0, fast_threshold]");
  Require(min_keypoints >= 0 && min_keypoints <= max_keypoints,
          "tracking.anchor.min_keypoints must be in [0, max_keypoints]");
  Require(ratio > 0 && ratio <= 1, "tracking.anchor.ratio must be in (0, 1]");
  Require(keyframes >= 1 && keyframes <= 30, "tracking.anchor.keyframes must be in [1, 30]");
  Require(std::isfinite(search_radius) && search_radius >= 0,
          "tracking.anchor.search_radius must be >= 0 pixels");
  Require(min_matches >= 3, "tracking.anchor.min_matches must be at least 3");
  Require(ransac_threshold > 0, "tracking.anchor.ransac_threshold must be positive");
  Require(ransac_iterations >= 1, "tracking.anchor.ransac_iterations must be at least 1");
  Require(fixed_alpha >= 0, "tracking.anchor.fixed_alpha must be >= 0 (0 = adaptive)");
  Require(alpha_min > 0 && alpha_max >= alpha_min,
          "tracking.anchor.alpha_max must be >= alpha_min > 0");
  Require(min_depth >= 0 && max_depth > min_depth,
          "tracking.anchor.max_depth must exceed tracking.anchor.min_depth");
  Require(depth_noise_px >= 0, "tracking.anchor.depth_noise_px must be >= 0");
  Require(keypoint_noise_px > 0, "tracking.anchor.keypoint_noise_px must be positive");
  Require(std::isfinite(keypoint_noise_scale_power) && keypoint_noise_scale_power >= 0 &&
              keypoint_noise_scale_power <= 4,
          "tracking.anchor.keypoint_noise_scale_power must be in [0, 4], got ",
          keypoint_noise_scale_power);
  Require(baseline >= 0, "tracking.anchor.baseline must be >= 0");
}

void KeyframeOptions::Validate() const {
  Require(overlap_threshold >= 0 && overlap_threshold <= 1,
          "tracking.keyframes.overlap_threshold must be in [0, 1]");
  Require(mapping_interval >= 1, "tracking.keyframes.mapping_interval must be at least 1");
  Require(window >= 1 && window <= 1000, "tracking.keyframes.window must be in [1, 1000]");
}

void TrackingOptions::Validate() const {
  Require(min_inlier_ratio >= 0 && min_inlier_ratio <= 1,
          "tracking.min_inlier_ratio must be in [0, 1]");
  Require(min_source_points >= 10, "tracking.min_source_points must be at least 10");
  Require(max_correction_m > 0, "tracking.max_correction_m must be positive");
  Require(max_correction_deg > 0, "tracking.max_correction_deg must be positive");
  Require(std::isfinite(weak_view_ratio) && weak_view_ratio >= 0 && weak_view_ratio < 1,
          "tracking.weak_view_ratio must be in [0, 1), got ", weak_view_ratio);
}

void TrackerConfig::Validate() const {
  tracking.Validate();
  source.Validate();
  map.Validate();
  gicp.Validate();
  anchor.Validate();
  keyframes.Validate();
}

Tracker::Tracker(const PinholeCamera& camera, const TrackerConfig& config, const MapTarget& map,
                 ThreadPool& pool, const SE3& initial_pose)
    : camera_(camera), config_(config), map_(map), pool_(pool), initial_pose_(initial_pose) {
  camera_.Validate("tracking camera");
  config_.Validate();
  // The pipeline sets the rig's baseline; a Tracker used without one takes a Kinect-like 7.5 cm.
  if (config_.anchor.baseline == 0) config_.anchor.baseline = 0.075;
  Require(initial_pose.AllFinite(), "tracking: initial pose is not finite");
  if (config_.tracking.anchors) extractor_ = std::make_unique<FeatureExtractor>(config_.anchor);
}

Tracker::~Tracker() = default;

std::vector<Anchor> Tracker::MakeAnchors(const FeatureSet& cur, const SE3* predicted,
                                         int* candidates, RansacResult* ransac) const {
  std::vector<Vec3> a, b;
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
  for (const auto& kf : keyframe_features_) {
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
  if (static_cast<int>(a.size()) < config_.anchor.min_matches) return out;
  *ransac = RansacRigid(a, b, config_.anchor.ransac_threshold, config_.anchor.ransac_iterations,
                        static_cast<uint64_t>(frames_));
  if (!ransac->ok || static_cast<int>(ransac->inliers.size()) < config_.anchor.min_matches)
    return out;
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
  }
  return out;
}

TrackingResult Tracker::Track(const TrackingInput& in) {
  const auto t_all = Clock::now();
  Require(in.depth != nullptr, "tracking: frame ", in.frame, " has no depth");
  TrackingResult r;
  r.frame = in.frame;
  ++frames_;

  SE3 pred = initial_pose_;
  if (have_last_)
    pred =
        config_.tracking.constant_velocity && have_velocity_ ? last_pose_ * velocity_ : last_pose_;
  r.predicted = pred;
  r.relocalized = last_lost_;

  // Keypoint extraction (single-threaded in OpenCV) and the source and target preparation are
  // independent: with two or more threads they run side by side, the preparation on one thread
  // (its results do not depend on the thread count), so the second core is not idle during
  // extraction.
  PreparedCloud src;
  FeatureSet feats;
  const std::shared_ptr<const MapSnapshot> snap = map_.Snapshot();
  const bool anchors_on = config_.tracking.anchors && in.rgb != nullptr && extractor_;
  auto extract = [&] {
    const auto t = Clock::now();
    if (anchors_on) feats = extractor_->Extract(*in.rgb, *in.depth, camera_);
    r.ms_anchors = Ms(t);
  };
  auto prepare = [&](ThreadPool* pool) {
    auto t = Clock::now();
    src = PrepareDepthCloud(*in.depth, nullptr, camera_, config_.source, pool);
    r.ms_source = Ms(t);
    t = Clock::now();
    if (!target_ || target_->version() != snap->version) {
      std::vector<double> gates = config_.gicp.Gates(true);
      target_ = std::make_unique<PreparedTarget>(snap, gates, pool);
    }
    r.ms_target = Ms(t);
  };
  if (anchors_on && pool_.size() > 1) {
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
  r.source_points = static_cast<int>(src.size());
  r.map_version = snap->version;

  auto lost = [&](std::string why) {
    r.status = TrackingStatus::kLost;
    r.reason = std::move(why);
    r.world_from_cam = pred;
    last_pose_ = pred;
    have_last_ = true;
    last_lost_ = true;
    r.ms_total = Ms(t_all);
    return r;
  };
  auto remember_keyframe = [&](const SE3& pose) {
    if (!anchors_on) return;
    keyframe_features_.push_back(KeyframeFeatures{in.frame, pose, std::move(feats)});
    while (static_cast<int>(keyframe_features_.size()) > config_.anchor.keyframes)
      keyframe_features_.erase(keyframe_features_.begin());
  };

  const int min_points = config_.tracking.min_source_points;
  if (r.source_points < min_points)
    return lost(Str("only ", r.source_points, " valid depth points (< ", min_points, ")"));

  if (snap->gaussians.size() == 0) {
    // The first usable frame defines the map.
    r.status = TrackingStatus::kInitialized;
    r.converged = true;
    r.inlier_ratio = 1.0;
    r.world_from_cam = pred;
    r.keyframe = KeyframeKind::kFirst;
    remember_keyframe(pred);
    last_pose_ = pred;
    have_last_ = true;
    last_lost_ = false;
    last_mapping_keyframe_ = in.frame;
    r.ms_total = Ms(t_all);
    return r;
  }

  std::vector<Anchor> anchors;
  RansacResult ransac;
  auto t = Clock::now();
  if (anchors_on && !keyframe_features_.empty())
    anchors = MakeAnchors(feats, last_lost_ ? nullptr : &pred, &r.anchor_candidates, &ransac);
  r.ms_anchors += Ms(t);

  SE3 init = pred;
  if (last_lost_ && !anchors.empty()) init = ransac.b_from_a;  // re-localise from the anchors
  AlignOptions ao;
  ao.gates = config_.gicp.Gates(last_lost_);
  ao.use_anchors = !anchors.empty();
  ao.fixed_alpha = config_.anchor.fixed_alpha;
  ao.alpha_min = config_.anchor.alpha_min;
  ao.alpha_max = config_.anchor.alpha_max;
  t = Clock::now();
  const GicpResult g = AlignGicp(src, *target_, anchors, init, config_.gicp, ao, &pool_);
  r.ms_align = Ms(t);
  r.converged = g.converged;
  r.iterations = g.iterations;
  r.correspondences = g.correspondences;
  r.inlier_ratio = g.inlier_ratio;
  r.anchor_count = g.anchors_used;
  r.alpha = g.alpha;
  r.fitness_error = g.fitness_rms;
  r.degenerate_directions = g.degenerate_directions;
  r.geo_weakest_ratio = g.geo_weakest_ratio;

  if (!g.world_from_source.AllFinite()) return lost("non-finite pose");
  if (g.correspondences < config_.gicp.min_correspondences)
    return lost(Str("only ", g.correspondences, " correspondences (< ",
                    config_.gicp.min_correspondences, ")"));
  if (g.inlier_ratio < config_.tracking.min_inlier_ratio)
    return lost(Str("inlier ratio ", g.inlier_ratio, " < ", config_.tracking.min_inlier_ratio));
  const SE3 correction = pred.Inverse() * g.world_from_source;
  if (!last_lost_ && (correction.TranslationNorm() > config_.tracking.max_correction_m ||
                      correction.AngleRad() * 180.0 / M_PI > config_.tracking.max_correction_deg))
    return lost(Str("correction from the prediction too large (", correction.TranslationNorm(),
                    " m, ", correction.AngleRad() * 180.0 / M_PI, " deg)"));

  r.status = TrackingStatus::kOk;
  r.world_from_cam = g.world_from_source;
  r.weak_view = r.anchor_count == 0 && g.geo_weakest_ratio < config_.tracking.weak_view_ratio;
  if (g.inlier_ratio < config_.keyframes.overlap_threshold)
    r.keyframe = KeyframeKind::kTracking;
  else if (in.frame - last_mapping_keyframe_ >= config_.keyframes.mapping_interval)
    r.keyframe = KeyframeKind::kMapping;
  if (r.keyframe != KeyframeKind::kNone) {
    last_mapping_keyframe_ = in.frame;
    remember_keyframe(r.world_from_cam);
  }
  if (!last_lost_) {
    if (g.degenerate_directions > 0 && have_velocity_) {
      // Part of the motion was not observed (it is the prediction itself): do not feed it back
      // as velocity; let the motion model decay towards standing still instead.
      velocity_ = SE3::Exp(0.5 * velocity_.Log());
    } else {
      velocity_ = last_pose_.Inverse() * r.world_from_cam;
    }
    have_velocity_ = true;
  }
  last_pose_ = r.world_from_cam;
  last_lost_ = false;
  r.ms_total = Ms(t_all);
  return r;
}

}  // namespace nsl::tracking
