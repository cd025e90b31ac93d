#include "nslslam/tracking/tracker.h"

#include "nslslam/tracking/depth_keyframe_map.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <thread>

#include "scene_util.h"
#include "test_util.h"

namespace nsl::tracking {
namespace {

const PinholeCamera kCam(170, 170, 105.5, 59.5, 212, 120);

// A smooth trajectory through the box room.
SE3 PoseAt(int i) {
  const double s = 0.01 * i;
  return SE3(so3::Exp(Vec3(0.05 * std::sin(s), 0.3 * s, 0.02 * s)),
             Vec3(0.4 * s, 0.05 * std::sin(3 * s), -0.3 + 0.2 * s));
}

struct Harness {
  test::BoxScene scene;
  ThreadPool pool{2};
  TrackerConfig config;
  std::unique_ptr<DepthKeyframeMap> map;
  std::unique_ptr<Tracker> tracker;
  explicit Harness(bool anchors) {
    config.tracking.anchors = anchors;
    map = std::make_unique<DepthKeyframeMap>(config.map, config.keyframes.window, &pool);
    tracker = std::make_unique<Tracker>(kCam, config, *map, pool, PoseAt(0));
  }
  TrackingResult Step(int frame, const DepthImage& depth, const ImageRgb8* rgb) {
    TrackingInput in;
    in.frame = frame;
    in.depth = &depth;
    in.rgb = rgb;
    TrackingResult r = tracker->Track(in);
    if (r.keyframe != KeyframeKind::kNone)
      map->InsertKeyframe({frame, &depth, rgb, kCam, r.world_from_cam});
    return r;
  }
  TrackingResult Frame(int i, const SE3& truth) {
    DepthImage d;
    ImageRgb8 c;
    scene.Render(kCam, truth, &d, &c);
    return Step(i, d, &c);
  }
};

// A sensor that sends its last depth image again (a stalled stream): the frame is reported as
// repeated; held, it keeps the last pose exactly, and tracking goes on from the next real image.
TEST(Tracker, ARepeatedDepthImageIsReportedAndHeldAtTheLastPose) {
  for (RepeatHandling handling : {RepeatHandling::kTrack, RepeatHandling::kHold}) {
    Harness run(/*anchors=*/true);
    run.config.tracking.repeated_images = handling;
    run.tracker = std::make_unique<Tracker>(kCam, run.config, *run.map, run.pool, PoseAt(0));
    DepthImage last_depth;
    SE3 last_pose;
    for (int i = 0; i < 12; ++i) {
      DepthImage d;
      ImageRgb8 c;
      run.scene.Render(kCam, PoseAt(i), &d, &c);
      if (i == 6) d = last_depth;  // frame 6 repeats frame 5's depth; its colour is new
      const TrackingResult r = run.Step(i, d, &c);
      ASSERT_TRUE(r.ok()) << ToName(handling) << " frame " << i << ": " << r.lost_detail;
      EXPECT_EQ(r.repeated, i == 6 ? RepeatedImage::kDepth : RepeatedImage::kNone)
          << ToName(handling) << " frame " << i;
      if (i == 6 && handling == RepeatHandling::kHold) {
        EXPECT_EQ(r.world_from_cam.Translation(), last_pose.Translation());
        EXPECT_EQ(r.keyframe, KeyframeKind::kNone);
      }
      if (i != 6) {
        EXPECT_LT((r.world_from_cam.Translation() - PoseAt(i).Translation()).norm(), 0.005)
            << ToName(handling) << " frame " << i;
      }
      last_depth = d;
      last_pose = r.world_from_cam;
    }
  }
}

TEST(Tracker, TracksASmoothTrajectoryWithKeyframePolicy) {
  for (bool anchors : {false, true}) {
    Harness run(anchors);
    double max_err = 0;
    int mapping = 0;
    for (int i = 0; i < 25; ++i) {
      const TrackingResult r = run.Frame(i, PoseAt(i));
      if (i == 0) {
        EXPECT_EQ(r.status, TrackingStatus::kInitialized);
        EXPECT_EQ(r.keyframe, KeyframeKind::kFirst);
        continue;
      }
      ASSERT_EQ(r.status, TrackingStatus::kOk) << "frame " << i << ": " << r.lost_detail;
      EXPECT_TRUE(r.lost_detail.empty());
      // The box room constrains every direction by depth alone.
      EXPECT_FALSE(r.weak_view) << "frame " << i << ", ratio " << r.alignment.geo_weakest_ratio;
      EXPECT_GT(r.alignment.geo_weakest_ratio, 0.003) << "frame " << i;
      if (r.keyframe == KeyframeKind::kMapping) ++mapping;
      if (r.keyframe == KeyframeKind::kTracking) {
        EXPECT_LT(r.alignment.inlier_ratio, 0.8);
      }
      if (anchors && i > 1) {
        EXPECT_GE(r.alignment.anchors_used, 5) << i;
        EXPECT_GE(r.alignment.alpha, 1e-3);
        EXPECT_LE(r.alignment.alpha, 1e3);
      }
      max_err = std::max(max_err, (PoseAt(i).Inverse() * r.world_from_cam).TranslationNorm());
    }
    EXPECT_LT(max_err, 0.01) << "anchors " << anchors;
    EXPECT_GE(mapping, 1);  // every 10 frames without another keyframe
    EXPECT_GE(run.map->Statistics().keyframes, 3);
  }
}

TEST(Tracker, EmptyNanAndUnrelatedFramesAreLostAndTrackingRecovers) {
  Harness run(true);
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(run.Frame(i, PoseAt(i)).ok());
  // No depth at all.
  const TrackingResult empty = run.Step(5, DepthImage(kCam.width, kCam.height, 0.0f), nullptr);
  EXPECT_EQ(empty.status, TrackingStatus::kLost);
  EXPECT_EQ(empty.lost_reason, LostReason::kTooFewDepthPoints);
  EXPECT_NE(empty.lost_detail.find("valid depth points"), std::string::npos) << empty.lost_detail;
  EXPECT_EQ(empty.keyframe, KeyframeKind::kNone);
  EXPECT_TRUE(empty.world_from_cam.AllFinite());
  // NaN depth is invalid depth.
  const TrackingResult nan =
      run.Step(6, DepthImage(kCam.width, kCam.height, std::nanf("")), nullptr);
  EXPECT_EQ(nan.status, TrackingStatus::kLost);
  // A frame of something that is not in the map: a flat wall 0.5 m away, far from any surface.
  const TrackingResult other = run.Step(7, DepthImage(kCam.width, kCam.height, 0.5f), nullptr);
  EXPECT_EQ(other.status, TrackingStatus::kLost) << other.alignment.inlier_ratio;
  EXPECT_FALSE(other.lost_detail.empty());
  EXPECT_NE(other.lost_reason, LostReason::kNone);
  // The real scene again: re-localised against the map.
  const TrackingResult back = run.Frame(8, PoseAt(8));
  EXPECT_EQ(back.status, TrackingStatus::kOk) << back.lost_detail;
  EXPECT_TRUE(back.relocalized);
  EXPECT_EQ(back.lost_reason, LostReason::kNone);
  EXPECT_LT((PoseAt(8).Inverse() * back.world_from_cam).TranslationNorm(), 0.01);
  const TrackingResult next = run.Frame(9, PoseAt(9));
  EXPECT_EQ(next.status, TrackingStatus::kOk);
  EXPECT_FALSE(next.relocalized);
}

// The camera reverses: the constant-velocity guess overshoots by twice the step, more than the
// correction a frame may apply. The frame is re-tracked from the last pose (a correction of one
// step from there) instead of being LOST or taking the large correction.
TEST(Tracker, ACorrectionTooLargeForThePredictionIsRetrackedFromTheLastPose) {
  for (bool anchors : {false, true}) {
    Harness run(anchors);
    run.config.tracking.max_correction_m = 0.012;
    run.tracker = std::make_unique<Tracker>(kCam, run.config, *run.map, run.pool, PoseAt(0));
    auto truth = [](int i) {
      const int x = i <= 5 ? i : 10 - i;  // out for 5 frames, then back
      return SE3::Trans(0.008 * x, 0, 0) * PoseAt(0);
    };
    int retracked = 0;
    for (int i = 0; i < 9; ++i) {
      const TrackingResult r = run.Frame(i, truth(i));
      ASSERT_TRUE(r.ok()) << "anchors " << anchors << ", frame " << i << ": " << r.lost_detail;
      EXPECT_LT((truth(i).Inverse() * r.world_from_cam).TranslationNorm(), 0.003) << i;
      // What a frame applies to the start it kept stays within the bound.
      if (!r.retracked.empty()) {
        ++retracked;
        EXPECT_EQ(i, 6) << r.retracked;
        EXPECT_EQ(r.retracked, "the last pose");
      }
    }
    EXPECT_EQ(retracked, 1) << "anchors " << anchors;
  }
  // Without the last pose to fall back to (it is the prediction), a correction beyond the bound
  // is refused: LOST, with what was tried in the detail.
  Harness run(false);
  run.config.tracking.max_correction_m = 0.012;
  run.tracker = std::make_unique<Tracker>(kCam, run.config, *run.map, run.pool, PoseAt(0));
  ASSERT_TRUE(run.Frame(0, PoseAt(0)).ok());
  const TrackingResult jump = run.Frame(1, SE3::Trans(0.02, 0, 0) * PoseAt(0));
  EXPECT_EQ(jump.status, TrackingStatus::kLost);
  EXPECT_EQ(jump.lost_reason, LostReason::kCorrectionTooLarge);
  EXPECT_NE(jump.lost_detail.find("re-tracking"), std::string::npos) << jump.lost_detail;
  EXPECT_LT((jump.world_from_cam.Inverse() * PoseAt(0)).TranslationNorm(), 1e-12);
  // The bound grows with the frames lost: the next frame (two frame-steps of motion allowed)
  // re-localises.
  const TrackingResult back = run.Frame(2, SE3::Trans(0.02, 0, 0) * PoseAt(0));
  EXPECT_TRUE(back.ok()) << back.lost_detail;
  EXPECT_TRUE(back.relocalized);
}

// A camera that speeds up to twice the per-frame bound in one frame: the alignment from the
// prediction finds it within the bound of the prediction, but it moved farther from the last pose
// than a frame allows, and re-tracking from the last pose cannot reach it either: LOST, and the
// next frame re-localises with the bound grown.
TEST(Tracker, APoseFartherFromTheLastOneThanTheBoundIsNotAccepted) {
  Harness run(false);
  run.config.tracking.max_correction_m = 0.012;
  run.tracker = std::make_unique<Tracker>(kCam, run.config, *run.map, run.pool, PoseAt(0));
  const double x[] = {0.0, 0.008, 0.016, 0.030, 0.038};
  auto truth = [&](int i) { return SE3::Trans(x[i], 0, 0) * PoseAt(0); };
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(run.Frame(i, truth(i)).ok()) << i;
  const TrackingResult fast = run.Frame(3, truth(3));
  EXPECT_EQ(fast.status, TrackingStatus::kLost);
  EXPECT_EQ(fast.lost_reason, LostReason::kCorrectionTooLarge);
  EXPECT_NE(fast.lost_detail.find("from the last pose"), std::string::npos) << fast.lost_detail;
  const TrackingResult back = run.Frame(4, truth(4));
  EXPECT_TRUE(back.ok()) << back.lost_detail;
  EXPECT_LT((truth(4).Inverse() * back.world_from_cam).TranslationNorm(), 0.003);
}

// The camera jumps back to where it was 32 frames earlier (frames the sensor dropped): 0.45 m and
// 13 deg from the last pose, three times what a frame may move. The alignment from the prediction
// is refused, and the frame is re-localised against the earlier keyframes instead of being taken
// to a wrong surface within the bound; tracking goes on from there. With re-localisation off the
// jump is LOST, never accepted wrongly.
TEST(Tracker, AJumpBackToAnEarlierPlaceIsRelocalisedAgainstEarlierKeyframes) {
  auto truth = [](int i) {
    return SE3(so3::Exp(Vec3(0.0, 0.007 * i, 0.0)), Vec3(0.014 * i, 0.0, -0.3 + 0.004 * i));
  };
  for (const int keyframes : {100, 0}) {
    Harness run(true);
    run.config.relocalize.keyframes = keyframes;
    run.tracker = std::make_unique<Tracker>(kCam, run.config, *run.map, run.pool, truth(0));
    for (int i = 0; i < 40; ++i) {
      const TrackingResult r = run.Frame(i, truth(i));
      ASSERT_TRUE(r.ok()) << "frame " << i << ": " << r.lost_detail;
      ASSERT_LT((truth(i).Inverse() * r.world_from_cam).TranslationNorm(), 0.01) << i;
    }
    const SE3 jump = truth(39).Inverse() * truth(7);
    ASSERT_GT(jump.TranslationNorm(), 3 * run.config.tracking.max_correction_m);
    int recovered = -1;
    for (int k = 0; k < 5; ++k) {
      const TrackingResult r = run.Frame(40 + k, truth(7 + k));
      const double err = (truth(7 + k).Inverse() * r.world_from_cam).TranslationNorm();
      if (r.ok()) {
        // Never a wrong pose passed off as tracked.
        EXPECT_LT(err, 0.01) << "keyframes " << keyframes << ", frame " << 40 + k << ", "
                             << r.retracked;
        if (recovered < 0) {
          recovered = k;
          EXPECT_TRUE(r.relocalized);
        }
      } else {
        EXPECT_EQ(r.lost_reason, LostReason::kCorrectionTooLarge) << r.lost_detail;
      }
    }
    if (keyframes > 0) {
      EXPECT_EQ(recovered, 0) << "the jump frame itself is re-localised";
    } else {
      EXPECT_NE(recovered, 0) << "without the history the jump cannot be accepted";
    }
  }
  TrackerConfig c;
  c.relocalize.min_inliers = 2;
  test::ExpectErrorContaining([&] { c.Validate(); }, {"relocalize.min_inliers must be"});
}

// A flat wall filling the view: depth alone cannot tell a slide along it (three directions
// unobserved). Without anchors every frame is OK (it matches the map) but reported as a weak view.
TEST(Tracker, AFlatWallWithoutAnchorsIsReportedAsAWeakView) {
  Harness run(true);
  const DepthImage wall(kCam.width, kCam.height, 1.0f);
  EXPECT_EQ(run.Step(0, wall, nullptr).status, TrackingStatus::kInitialized);
  for (int i = 1; i < 4; ++i) {
    const TrackingResult r = run.Step(i, wall, nullptr);
    ASSERT_EQ(r.status, TrackingStatus::kOk) << "frame " << i << ": " << r.lost_detail;
    EXPECT_EQ(r.alignment.anchors_used, 0);
    EXPECT_LT(r.alignment.geo_weakest_ratio, 0.003) << "frame " << i;
    EXPECT_TRUE(r.weak_view) << "frame " << i;
    EXPECT_GT(r.alignment.degenerate_directions, 0) << "frame " << i;
  }
  // weak_view_ratio = 0 never reports; out-of-range values are refused.
  Harness off(true);
  off.config.tracking.weak_view_ratio = 0;
  off.tracker = std::make_unique<Tracker>(kCam, off.config, *off.map, off.pool, PoseAt(0));
  EXPECT_EQ(off.Step(0, wall, nullptr).status, TrackingStatus::kInitialized);
  const TrackingResult r = off.Step(1, wall, nullptr);
  EXPECT_EQ(r.status, TrackingStatus::kOk);
  EXPECT_FALSE(r.weak_view);
  TrackerConfig c;
  for (double bad : {-1.0, 1.0}) {
    c.tracking.weak_view_ratio = bad;
    test::ExpectErrorContaining([&] { c.Validate(); }, {"tracking.weak_view_ratio must be"});
  }
  c = TrackerConfig{};
  c.anchor.max_keypoints = 5;  // each member's messages carry its name
  test::ExpectErrorContaining([&] { c.Validate(); }, {"anchor.max_keypoints must be"});
}

// A turning camera tracked at 30 frames/s whose colour image of frame i is exposed later than
// its depth: row y at offset + readout ((y + 0.5) / H - 0.5) (readout 0: a global shutter).
struct TurningRun {
  TrackingResult last;
  double max_error_m = 0;  // of the tracked positions
};
template <typename PoseAt>
TurningRun TrackTurningCamera(const PoseAt& pose, double offset, double readout, int frames,
                              const TrackerConfig& config) {
  Harness run(true);
  run.config = config;
  run.config.tracking.anchors = true;
  TurningRun out;
  for (int i = 0; i < frames; ++i) {
    const double t = i / 30.0;
    DepthImage depth, unused;
    ImageRgb8 rgb;
    run.scene.Render(kCam, pose(t), &depth);
    run.scene.RenderRows(
        kCam, [&](int y) { return pose(t + offset + readout * ((y + 0.5) / kCam.height - 0.5)); },
        &unused, &rgb);
    TrackingInput in;
    in.frame = i;
    in.depth = &depth;
    in.rgb = &rgb;
    in.timestamp = t;
    // The harness starts at PoseAt(0); this trajectory starts elsewhere.
    if (i == 0)
      run.tracker = std::make_unique<Tracker>(kCam, run.config, *run.map, run.pool, pose(0));
    out.last = run.tracker->Track(in);
    if (out.last.keyframe != KeyframeKind::kNone)
      run.map->InsertKeyframe({i, &depth, &rgb, kCam, out.last.world_from_cam});
    EXPECT_TRUE(out.last.ok()) << "frame " << i << ": " << out.last.lost_detail;
    if (!out.last.ok()) break;
    out.max_error_m =
        std::max(out.max_error_m, (pose(t).Inverse() * out.last.world_from_cam).TranslationNorm());
  }
  return out;
}

// A camera that turns back and forth at up to 115 deg/s while its colour clock runs late: the
// colour image of frame i is exposed `offset` seconds after its depth. The tracker estimates the
// offset from the turning frames and tracks as it does with synchronised streams; with
// synchronised streams the estimate stays near zero.
TEST(Tracker, EstimatesTheColourDepthTimeOffsetOfATurningCamera) {
  auto pose = [](double t) {
    return SE3(so3::Exp(Vec3(0.05 * std::sin(3 * t), 0.5 * std::sin(4 * t), 0.0)),
               Vec3(0.3 * std::sin(t), 0.05 * std::sin(2 * t), -0.3 + 0.1 * t));
  };
  for (double offset : {0.015, 0.0}) {
    const TurningRun run = TrackTurningCamera(pose, offset, 0.0, 45, TrackerConfig());
    EXPECT_NEAR(run.last.rgb_time_offset_ms, offset * 1e3, 3.0);
    EXPECT_LT(run.max_error_m, 0.01) << "offset " << offset;
    // The last frame's colour exposure relative to its depth instant (what the backend uses): the
    // camera's true motion over the offset, 1.6 deg at this frame for 15 ms.
    const double t = 44 / 30.0;
    const SE3 truth = pose(t).Inverse() * pose(t + offset);
    EXPECT_LT((truth.Inverse() * run.last.depth_from_rgb).AngleDeg(), 0.4) << "offset " << offset;
    if (offset > 0) {
      EXPECT_GT(truth.AngleDeg(), 1.0);
    }
  }
}

// The same with a rolling-shutter colour camera. The tracker estimates the readout with the
// offset from the turning frames (an option, off by default); with a global shutter the readout
// estimate stays near zero.
TEST(Tracker, EstimatesTheColourReadoutOfARollingShutter) {
  auto pose = [](double t) {
    return SE3(so3::Exp(Vec3(0.4 * std::sin(3 * t), 0.1 * std::sin(4 * t), 0.0)),
               Vec3(0.3 * std::sin(t), 0.05 * std::sin(2 * t), -0.3 + 0.1 * t));
  };
  TrackerConfig config;
  config.anchor.estimate_rgb_rolling_shutter = true;
  for (const auto& [offset, readout] : {std::pair{0.01, 0.025}, std::pair{0.01, 0.0}}) {
    const TurningRun run = TrackTurningCamera(pose, offset, readout, 60, config);
    EXPECT_NEAR(run.last.rgb_shutter.readout * 1e3, readout * 1e3, 5.0) << "readout " << readout;
    EXPECT_NEAR(run.last.rgb_time_offset_ms, offset * 1e3, 3.0) << "readout " << readout;
    EXPECT_LT(run.max_error_m, 0.01) << "readout " << readout;
  }
}

TEST(DepthKeyframeMap, VersionedWindowedSnapshots) {
  ThreadPool pool(1);
  DepthMapOptions o;
  DepthKeyframeMap map(o, 3, &pool);
  EXPECT_EQ(map.Version(), 0u);
  EXPECT_EQ(map.Snapshot()->gaussians.size(), 0u);
  const test::BoxScene scene;
  std::vector<std::shared_ptr<const MapSnapshot>> kept;
  for (int i = 0; i < 5; ++i) {
    DepthImage d;
    scene.Render(kCam, PoseAt(10 * i), &d);
    map.InsertKeyframe({10 * i, &d, nullptr, kCam, PoseAt(10 * i)});
    kept.push_back(map.Snapshot());
    EXPECT_EQ(map.Version(), static_cast<uint64_t>(i + 1));
  }
  EXPECT_EQ(kept.back()->keyframe_frames, (std::vector<int>{20, 30, 40}));
  EXPECT_EQ(kept.front()->keyframe_frames, (std::vector<int>{0}));  // old snapshots never change
  const GaussianSet& g = kept.back()->gaussians;
  g.Validate();
  EXPECT_GT(g.size(), 100u);
  EXPECT_EQ(map.Statistics().keyframes, 5);
  EXPECT_GE(map.Gaussians().size(), g.size());
}

// A camera that keeps circling the same box: the keyframes older than the window are thinned to
// the Gaussians the export keeps, so what the map holds stops growing with the run, and the
// export is the same Gaussian for Gaussian as an unthinned map's (a window longer than the run).
TEST(DepthKeyframeMap, KeyframesOlderThanTheWindowHoldOnlyWhatTheExportKeeps) {
  ThreadPool pool(1);
  const test::BoxScene scene;
  for (KeepInVoxel keep : {KeepInVoxel::kNewest, KeepInVoxel::kOldest}) {
    DepthMapOptions o;
    o.keep = keep;
    DepthKeyframeMap thinned(o, 3, &pool), whole(o, 1000, &pool);
    std::vector<size_t> held;
    for (int lap = 0; lap < 3; ++lap) {
      for (int i = 0; i < 8; ++i) {
        DepthImage d;
        const SE3 pose = PoseAt(6 * i);
        scene.Render(kCam, pose, &d);
        thinned.InsertKeyframe({100 * lap + i, &d, nullptr, kCam, pose});
        whole.InsertKeyframe({100 * lap + i, &d, nullptr, kCam, pose});
      }
      held.push_back(thinned.Statistics().gaussians);
    }
    const GaussianSet a = thinned.Gaussians(), b = whole.Gaussians();
    ASSERT_EQ(a.size(), b.size()) << ToName(keep);
    for (size_t i = 0; i < a.size(); ++i) {
      ASSERT_EQ(a.means[i], b.means[i]) << ToName(keep) << " Gaussian " << i;
      ASSERT_EQ(a.scales[i], b.scales[i]) << ToName(keep) << " Gaussian " << i;
    }
    // Laps 2 and 3 see nothing new: only the window's three whole clouds are added, no more.
    EXPECT_LT(held[2], held[1] + held[1] / 20) << ToName(keep);
    EXPECT_GT(whole.Statistics().gaussians, 2 * held[2]) << ToName(keep);
  }
}

// The camera comes back to where it started after the window moved on: with revisits the
// snapshot also holds the first keyframe (the only older one within the radius), without them
// only the window.
TEST(DepthKeyframeMap, TheTargetHoldsOlderKeyframesSeenFromNearTheNewestOne) {
  ThreadPool pool(1);
  const test::BoxScene scene;
  for (int revisits : {0, 2}) {
    DepthMapOptions o;
    o.revisit_keyframes = revisits;
    o.revisit_radius = 0.1;
    DepthKeyframeMap map(o, 3, &pool);
    size_t window_only = 0;
    for (int frame : {0, 40, 80, 120, 160, 5}) {
      DepthImage d;
      scene.Render(kCam, PoseAt(frame), &d);
      map.InsertKeyframe({frame, &d, nullptr, kCam, PoseAt(frame)});
      if (frame == 160) window_only = map.Snapshot()->gaussians.size();
    }
    const MapSnapshot& snap = *map.Snapshot();
    const std::vector<int> want =
        revisits > 0 ? std::vector<int>{0, 120, 160, 5} : std::vector<int>{120, 160, 5};
    EXPECT_EQ(snap.keyframe_frames, want) << revisits << " revisits";
    snap.gaussians.Validate();
    if (revisits > 0) {
      EXPECT_GT(snap.gaussians.size(), window_only / 2);
    }
  }
  DepthMapOptions bad;
  bad.revisit_radius = -1;
  EXPECT_THROW(bad.Validate(), Error);
}

// Two keyframes of the same wall, the second 5 mm nearer: where they overlap a voxel keeps the
// newest keyframe's Gaussian by default and the oldest one's with keep = oldest.
TEST(DepthKeyframeMap, OverlappingKeyframesKeepTheNewestOrTheOldest) {
  ThreadPool pool(1);
  for (KeepInVoxel keep : {KeepInVoxel::kNewest, KeepInVoxel::kOldest}) {
    DepthMapOptions o;
    o.keep = keep;
    DepthKeyframeMap map(o, 30, &pool);
    for (int k = 0; k < 2; ++k) {
      const DepthImage wall(kCam.width, kCam.height, 1.0f - 0.005f * k);
      map.InsertKeyframe({k, &wall, nullptr, kCam, SE3()});
    }
    const GaussianSet& g = map.Snapshot()->gaussians;
    ASSERT_GT(g.size(), 50u);
    const float want = keep == KeepInVoxel::kNewest ? 0.995f : 1.0f;
    int kept = 0;
    for (const Vec3f& m : g.means) kept += std::abs(m.z() - want) < 1e-4f ? 1 : 0;
    EXPECT_GT(kept, 0.95 * g.size()) << ToName(keep);
  }
}

TEST(DepthKeyframeMap, CorrectedKeyframePosesMoveTheirGaussiansRigidly) {
  ThreadPool pool(1);
  DepthMapOptions o;
  o.target_voxel = 0;  // keep every Gaussian, so that the two snapshots match one to one
  DepthKeyframeMap map(o, 30, &pool);
  const test::BoxScene scene;
  for (int i = 0; i < 2; ++i) {
    DepthImage d;
    scene.Render(kCam, PoseAt(10 * i), &d);
    map.InsertKeyframe({10 * i, &d, nullptr, kCam, PoseAt(10 * i)});
  }
  const auto before = map.Snapshot();
  // Keyframe 10 (the newest, first in the snapshot) moves by delta; keyframe 0 stays.
  const SE3 delta(so3::Exp(Vec3(0.01, -0.02, 0.03)), Vec3(0.05, 0.0, -0.02));
  map.CorrectKeyframePoses({{10, delta * PoseAt(10)}});
  const auto after = map.Snapshot();
  EXPECT_EQ(after->version, before->version + 1);
  ASSERT_EQ(after->keyframe_poses.size(), 2u);
  EXPECT_LT((after->keyframe_poses[1].Inverse() * delta * PoseAt(10)).TranslationNorm(), 1e-12);
  EXPECT_LT((after->keyframe_poses[0].Inverse() * PoseAt(0)).TranslationNorm(), 1e-12);
  ASSERT_EQ(after->gaussians.size(), before->gaussians.size());
  DepthImage d10;
  scene.Render(kCam, PoseAt(10), &d10);
  const size_t n10 = PrepareDepthCloud(d10, nullptr, kCam, o, &pool).size();
  ASSERT_GT(n10, 100u);
  ASSERT_LT(n10, before->gaussians.size());
  double moved = 0, kept = 0;
  for (size_t i = 0; i < before->gaussians.size(); ++i) {
    const Vec3 b = before->gaussians.means[i].cast<double>();
    const Vec3 a = after->gaussians.means[i].cast<double>();
    if (i < n10)
      moved = std::max(moved, (a - delta * b).norm());
    else
      kept = std::max(kept, (a - b).norm());
  }
  EXPECT_LT(moved, 1e-5);
  EXPECT_EQ(kept, 0.0);
  test::ExpectErrorContaining(
      [&] {
        map.CorrectKeyframePoses({{5, PoseAt(5)}});
      },
      {"frame 5", "no keyframe"});
}

TEST(DepthKeyframeMap, ReadersNeverSeeAPartialSnapshot) {
  ThreadPool pool(1);
  DepthKeyframeMap map(DepthMapOptions(), 30, &pool);
  const test::BoxScene scene;
  std::atomic<bool> done{false};
  std::atomic<int> bad{0};
  std::thread reader([&] {
    while (!done) {
      const auto s = map.Snapshot();
      if (s->gaussians.means.size() != s->gaussians.covariances.size() ||
          s->keyframe_frames.size() != s->version)
        ++bad;
    }
  });
  for (int i = 0; i < 6; ++i) {
    DepthImage d;
    scene.Render(kCam, PoseAt(5 * i), &d);
    map.InsertKeyframe({i, &d, nullptr, kCam, PoseAt(5 * i)});
  }
  done = true;
  reader.join();
  EXPECT_EQ(bad.load(), 0);
}

}  // namespace
}  // namespace nsl::tracking
