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

// Threaded (with a queue of one keyframe, so that the tracker side waits and the two threads
// interleave; TSan checks it in CI) and in the caller's thread: the same keyframes, the same
// drift removed.
class BackendRun : public ::testing::TestWithParam<bool> {};

TEST_P(BackendRun, KeyframesFollowThePolicyAndBundleAdjustmentRemovesDrift) {
  const test::BoxScene scene;
  BackendOptions o;
  o.enabled = true;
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
  double tracked_err = 0, corrected_err = 0;
  for (int i = 0; i < n; ++i) {
    tracked_err = std::max(
        tracked_err, (Truth(i).Inverse() * tracked[static_cast<size_t>(i)]).TranslationNorm());
    corrected_err = std::max(
        corrected_err, (Truth(i).Inverse() * backend.Corrected(i, tracked[static_cast<size_t>(i)]))
                           .TranslationNorm());
  }
  EXPECT_GT(tracked_err, 0.04);
  EXPECT_LT(corrected_err, 0.4 * tracked_err) << "tracked " << tracked_err;
}

INSTANTIATE_TEST_SUITE_P(ThreadedAndNot, BackendRun, ::testing::Bool());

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
