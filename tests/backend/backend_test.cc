#include "nslslam/backend/backend.h"

#include <gtest/gtest.h>

#include "../tracking/scene_util.h"
#include "nslslam/core/error.h"

namespace nsl::backend {
namespace {

const PinholeCamera kCam(300, 300, 159.5, 119.5, 320, 240);

SE3 Truth(int i) {
  const double s = 0.02 * i;
  return SE3(so3::Exp(Vec3(0.03 * std::sin(s), 0.35 * s, 0.0)), Vec3(0.5 * s, 0.0, -0.4 + 0.3 * s));
}

// Tracked poses that drift: each frame's motion carries a small bias, as a front end's does.
std::vector<SE3> Drifting(int n) {
  const SE3 bias = SE3::Exp((Vec6() << 0.0, 0.0015, 0.0, 0.0012, 0.0, 0.0).finished());
  std::vector<SE3> out = {Truth(0)};
  for (int i = 1; i < n; ++i) out.push_back(out.back() * Truth(i - 1).Inverse() * Truth(i) * bias);
  return out;
}

// Feeds the drifting track: frame i's depth rendered at Truth(i), its colour from the camera
// depth_from_rgb further on, and `given` as the front end's estimate of that motion.
void FeedDrifting(Backend& backend, const std::vector<SE3>& tracked, const SE3& depth_from_rgb,
                  const SE3& given) {
  const test::BoxScene scene;
  for (size_t i = 0; i < tracked.size(); ++i) {
    const int f = static_cast<int>(i);
    DepthImage d, unused;
    ImageRgb8 c;
    scene.Render(kCam, Truth(f), &d);
    scene.Render(kCam, Truth(f) * depth_from_rgb, &unused, &c);
    backend.AddFrame(f, tracked[i], c, d, given);
  }
  backend.Finish();
}

// The largest position error of the poses along the backend (corrected) or as tracked.
double MaxError(const std::vector<SE3>& tracked, const Backend* corrected) {
  double e = 0;
  for (size_t i = 0; i < tracked.size(); ++i) {
    const int f = static_cast<int>(i);
    const SE3 pose = corrected ? corrected->Corrected(f, tracked[i]) : tracked[i];
    e = std::max(e, (Truth(f).Inverse() * pose).TranslationNorm());
  }
  return e;
}

// Threaded (with a queue of one keyframe, so that the tracker side waits and the two threads
// interleave; TSan checks it in CI) and in the caller's thread: the same keyframes, the same
// drift removed.
class BackendRun : public ::testing::TestWithParam<bool> {};

TEST_P(BackendRun, KeyframesFollowThePolicyAndBundleAdjustmentRemovesDrift) {
  const test::BoxScene scene;
  BackendOptions o;
  o.enabled = true;
  o.window_ba = true;
  o.loop_closure = false;
  o.threaded = GetParam();
  o.max_queue = 1;
  Backend backend(kCam, o);
  const int n = 40;
  const std::vector<SE3> tracked = Drifting(n);
  std::vector<int> keyframes;
  for (int i = 0; i < n; ++i) {
    DepthImage d;
    ImageRgb8 c;
    scene.Render(kCam, Truth(i), &d, &c);
    if (backend.AddFrame(i, tracked[static_cast<size_t>(i)], c, d)) keyframes.push_back(i);
  }
  EXPECT_THROW(backend.Statistics(), Error);  // results are read after Finish
  backend.Finish();
  backend.Finish();  // idempotent
  EXPECT_THROW(backend.AddFrame(n, SE3(), ImageRgb8(), DepthImage()), Error);
  ASSERT_GE(keyframes.size(), 4u);
  EXPECT_EQ(keyframes.front(), 0);
  for (size_t k = 1; k < keyframes.size(); ++k) {
    EXPECT_GE(keyframes[k] - keyframes[k - 1], o.min_frames);
    const SE3 m = tracked[static_cast<size_t>(keyframes[k - 1])].Inverse() *
                  tracked[static_cast<size_t>(keyframes[k])];
    EXPECT_TRUE(m.TranslationNorm() >= o.min_translation_m ||
                m.AngleRad() * 180 / M_PI >= o.min_rotation_deg);
  }
  EXPECT_EQ(backend.KeyframeFrames(), keyframes);
  const BackendStatistics& st = backend.Statistics();
  EXPECT_GT(st.landmarks, 50);
  EXPECT_GE(st.verified_pairs, static_cast<int>(keyframes.size()) - 1);
  EXPECT_EQ(st.solves, static_cast<int>(keyframes.size()) - 1);
  // The drift of the front end is gone from the backend's trajectory.
  const double tracked_err = MaxError(tracked, nullptr);
  EXPECT_GT(tracked_err, 0.04);
  EXPECT_LT(MaxError(tracked, &backend), 0.4 * tracked_err) << "tracked " << tracked_err;
}

INSTANTIATE_TEST_SUITE_P(ThreadedAndNot, BackendRun, ::testing::Bool());

// The colour image exposed after the depth, from a camera 1.7 deg and 4 mm on: given the front
// end's depth_from_rgb, the keypoints are read where their rays meet the depth and reprojected
// from the exposure, and the window removes the drift; read as if simultaneous it does worse.
TEST(Backend, KeypointsOfALateColourExposureArePlacedWithItsMotion) {
  const SE3 depth_from_rgb = SE3::Exp((Vec6() << 0.0, 0.03, 0.0, 0.004, 0.0, 0.0).finished());
  const std::vector<SE3> tracked = Drifting(40);
  auto run = [&](const SE3& given) {
    BackendOptions o;
    o.window_ba = true;
    o.loop_closure = false;
    o.threaded = false;
    Backend backend(kCam, o);
    FeedDrifting(backend, tracked, depth_from_rgb, given);
    return MaxError(tracked, &backend);
  };
  const double tracked_err = MaxError(tracked, nullptr);
  const double with = run(depth_from_rgb), without = run(SE3());
  EXPECT_LT(with, 0.4 * tracked_err) << "tracked " << tracked_err;
  EXPECT_LT(with, without) << "tracked " << tracked_err;
  EXPECT_THROW(
      Backend(kCam, BackendOptions())
          .AddFrame(0, SE3(), ImageRgb8(), DepthImage(), SE3(Quat::Identity(), Vec3(NAN, 0, 0))),
      Error);
}

// The window's solve keeps at most window_max_landmarks landmarks, shared over its keyframes, and
// still removes the drift.
TEST(Backend, TheWindowKeepsItsLandmarkBudgetAndStillRemovesDrift) {
  BackendOptions o;
  o.window_ba = true;
  o.loop_closure = false;
  o.threaded = false;
  o.window_max_landmarks = 60;
  Backend backend(kCam, o);
  const std::vector<SE3> tracked = Drifting(40);
  FeedDrifting(backend, tracked, SE3(), SE3());
  const BackendStatistics& st = backend.Statistics();
  ASSERT_GE(st.solves, 3);
  EXPECT_GT(st.landmarks, 3 * o.window_max_landmarks);  // the cap is what limits the solves
  for (int l : st.solve_landmarks) EXPECT_LE(l, o.window_max_landmarks);
  EXPECT_EQ(st.solve_landmarks.back(), o.window_max_landmarks);
  const double tracked_err = MaxError(tracked, nullptr);
  EXPECT_LT(MaxError(tracked, &backend), 0.4 * tracked_err) << "tracked " << tracked_err;
}

// A camera that turns 1.25 times around the box room on a small circle, tracked with a drift of
// 0.11 deg and 1 mm per frame: when it faces the first keyframes' walls again, the loop is found
// and the pose graph takes out most of the drift accumulated since.
SE3 Orbit(int i) {
  const double a = 4.0 * M_PI / 180.0 * i;  // 4 deg per frame
  return SE3(so3::Exp(Vec3(0.0, a, 0.0)), Vec3(0.3 * std::sin(a), 0.0, 0.3 * (1 - std::cos(a))));
}

struct LoopRun {
  std::vector<SE3> tracked;
  BackendStatistics stats;
  std::vector<SE3> corrected;
};

// Runs the backend over n frames rendered at `view(i)` and tracked at tracked[i].
template <typename View>
LoopRun RunBackend(const BackendOptions& o, const std::vector<SE3>& tracked, View view) {
  const test::BoxScene scene;
  Backend backend(kCam, o);
  for (size_t i = 0; i < tracked.size(); ++i) {
    DepthImage d;
    ImageRgb8 c;
    scene.Render(kCam, view(static_cast<int>(i)), &d, &c);
    backend.AddFrame(static_cast<int>(i), tracked[i], c, d);
  }
  backend.Finish();
  LoopRun out{tracked, backend.Statistics(), {}};
  for (size_t i = 0; i < tracked.size(); ++i)
    out.corrected.push_back(backend.Corrected(static_cast<int>(i), tracked[i]));
  return out;
}

TEST(Backend, ALoopIsFoundAndClosedByThePoseGraph) {
  const int n = 112;
  const SE3 bias = SE3::Exp((Vec6() << 0.0, 0.002, 0.0, 0.001, 0.0, 0.0).finished());
  std::vector<SE3> tracked = {Orbit(0)};
  for (int i = 1; i < n; ++i)
    tracked.push_back(tracked.back() * Orbit(i - 1).Inverse() * Orbit(i) * bias);
  BackendOptions o;
  o.enabled = true;
  o.loop_min_gap = 10;  // one turn is 18 keyframes
  for (const bool closure : {false, true}) {
    o.loop_closure = closure;
    const LoopRun run = RunBackend(o, tracked, Orbit);
    const auto end_error = [&](const std::vector<SE3>& poses) {
      return (Orbit(n - 1).Inverse() * poses.back()).TranslationNorm();
    };
    const double drift = end_error(tracked);
    ASSERT_GT(drift, 0.05);
    if (!closure) {
      EXPECT_EQ(run.stats.loops, 0);
      EXPECT_NEAR(end_error(run.corrected), drift, 1e-9);  // nothing else moves the poses
      continue;
    }
    EXPECT_GE(run.stats.loops, 1);
    EXPECT_EQ(run.stats.loops_refused, 0);
    EXPECT_GE(run.stats.pose_graph_ms.size(), 1u);
    EXPECT_LT(end_error(run.corrected), 0.5 * drift) << "drift " << drift;
    const double rot_drift = (Orbit(n - 1).Inverse() * tracked.back()).AngleRad();
    EXPECT_LT((Orbit(n - 1).Inverse() * run.corrected.back()).AngleRad(), 0.5 * rot_drift);
  }
}

// Repeated structure: the camera walks 0.8 m along the room and the frames from 45 on see exactly
// what the first ones saw (the same furniture one step over). Their features match with a
// consistent rigid motion, but one that contradicts the tracked 0.6 m: refused. Loops between the
// real views agree with the tracking and move nothing visibly; a false loop would pull the last
// frames back by 0.6 m.
TEST(Backend, RepeatedStructureElsewhereIsNotALoop) {
  const int n = 60;
  auto walk = [](int i) { return SE3::Trans(0.8 * i / 59.0, 0.0, -0.4); };
  std::vector<SE3> tracked;
  for (int i = 0; i < n; ++i) tracked.push_back(walk(i));
  BackendOptions o;
  o.enabled = true;
  o.loop_min_gap = 7;  // 10 keyframes: the repeated views meet only the first ones
  const LoopRun run = RunBackend(o, tracked, [&](int i) { return walk(i >= 45 ? i - 45 : i); });
  EXPECT_GE(run.stats.loops_refused, 1);
  double moved = 0;
  for (int i = 0; i < n; ++i)
    moved = std::max(
        moved, (tracked[static_cast<size_t>(i)].Inverse() * run.corrected[static_cast<size_t>(i)])
                   .TranslationNorm());
  EXPECT_LT(moved, 0.005);
  // Without the bound the repeated views are taken for a loop and pull the trajectory.
  o.loop_max_correction_m = 10;
  o.loop_max_correction_deg = 180;
  const LoopRun fooled = RunBackend(o, tracked, [&](int i) { return walk(i >= 45 ? i - 45 : i); });
  EXPECT_EQ(fooled.stats.loops_refused, 0);
  EXPECT_GT((tracked.back().Inverse() * fooled.corrected.back()).TranslationNorm(), 0.1);
}

// A keyframe the backend's thread cannot process (colour and depth sizes differ) fails there; the
// caller sees the error at the next AddFrame or at Finish, not a silent stop.
TEST(Backend, AFailureOnTheBackendThreadReachesTheCaller) {
  Backend b(kCam, BackendOptions());
  DepthImage d(kCam.width, kCam.height, 1.0f);
  ImageRgb8 wrong(kCam.width / 2, kCam.height);
  // The thread may fail before AddFrame returns (AddFrame rethrows) or after (Finish does).
  bool thrown = false;
  try {
    b.AddFrame(0, SE3(), wrong, d);
    b.Finish();
  } catch (const Error& e) {
    thrown = true;
    EXPECT_NE(std::string(e.what()).find("sizes differ"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(thrown);
  EXPECT_THROW(b.Finish(), Error);  // the failure stays reported
}

TEST(Backend, BadOptionsAndOutOfOrderFramesAreErrors) {
  BackendOptions o;
  o.window = 1;
  EXPECT_THROW(Backend(kCam, o), Error);
  o = BackendOptions();
  o.ba.pixel_sigma = -1;
  try {
    Backend b(kCam, o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("backend.ba"), std::string::npos) << e.what();
  }
  Backend b(kCam, BackendOptions());
  DepthImage d(kCam.width, kCam.height, 1.0f);
  ImageRgb8 c(kCam.width, kCam.height);
  EXPECT_TRUE(b.AddFrame(3, SE3(), c, d));
  EXPECT_THROW(b.AddFrame(2, SE3(), c, d), Error);
}

}  // namespace
}  // namespace nsl::backend
