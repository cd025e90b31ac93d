// The reference-free depth consistency check: exact depth of a box room under the true poses
// agrees to rounding; a pose off by a step disagrees by about the step; bad options are refused.

#include "nslslam/eval/depth_consistency.h"

#include <gtest/gtest.h>

#include "../tracking/scene_util.h"
#include "nslslam/core/error.h"

namespace nsl::eval {
namespace {

const PinholeCamera kCam(160, 160, 80, 60, 160, 120);

SE3 PoseAt(int i) {
  return SE3(so3::Exp(Vec3(0.0, 0.01 * i, 0.0)), Vec3(0.01 * i, 0.0, 0.005 * i));
}

TEST(DepthConsistency, TruePosesAgreeAndAStepDisagreesByAboutItsSize) {
  const test::BoxScene scene;
  DepthImage a, b;
  scene.Render(kCam, PoseAt(0), &a);
  scene.Render(kCam, PoseAt(5), &b);
  ConsistencyOptions o;
  o.pixel_stride = 2;
  const PairAgreement truth = MeasurePairAgreement(a, b, kCam, PoseAt(0).Inverse() * PoseAt(5), o);
  ASSERT_TRUE(truth.measured());
  EXPECT_GT(truth.count, 2000);
  // Nearest-pixel lookup on surfaces seen at an angle: a few millimetres at most.
  EXPECT_LT(truth.median_abs_error, 0.003);
  EXPECT_GT(truth.inlier_fraction, 0.9);
  // The same pair with frame b's pose 4 cm nearer the back wall, along the optical axis.
  const SE3 off = PoseAt(5) * SE3::Trans(0, 0, 0.04);
  const PairAgreement step = MeasurePairAgreement(a, b, kCam, PoseAt(0).Inverse() * off, o);
  ASSERT_TRUE(step.measured());
  EXPECT_GT(step.median_abs_error, 0.02);
  EXPECT_LT(step.median_abs_error, 0.06);
  EXPECT_LT(step.inlier_fraction, 0.3);

  const BaselineAgreement s = Summarize(5, {truth, step, PairAgreement{}});
  EXPECT_EQ(s.baseline, 5);
  EXPECT_EQ(s.pairs, 2);  // the unmeasured pair does not count
  EXPECT_NEAR(s.inlier_fraction, 0.5 * (truth.inlier_fraction + step.inlier_fraction), 1e-12);
  EXPECT_EQ(Summarize(1, {}).pairs, 0);
}

TEST(DepthConsistency, ImagesWithoutCommonDepthAreNotMeasured) {
  const DepthImage empty(kCam.width, kCam.height, 0.0f);
  const DepthImage wall(kCam.width, kCam.height, 2.0f);
  const ConsistencyOptions o;
  EXPECT_FALSE(MeasurePairAgreement(wall, empty, kCam, SE3(), o).measured());
  EXPECT_FALSE(MeasurePairAgreement(empty, wall, kCam, SE3(), o).measured());
  // Behind the camera: nothing lands in front of it.
  EXPECT_FALSE(MeasurePairAgreement(wall, wall, kCam, SE3::Trans(0, 0, -5.0), o).measured());
  const DepthImage small(10, 10, 1.0f);
  EXPECT_THROW(MeasurePairAgreement(small, wall, kCam, SE3(), o), Error);
}

TEST(DepthConsistency, OptionsNameTheBadField) {
  const auto message = [](ConsistencyOptions o) {
    try {
      o.Validate();
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  ConsistencyOptions o;
  EXPECT_EQ(message(o), "");
  EXPECT_EQ(o.BaselineList(), (std::vector<int>{1, 10, 30}));
  o.baselines = "10 1";
  EXPECT_NE(message(o).find("ascending"), std::string::npos);
  o.baselines = "1 x";
  EXPECT_NE(message(o).find("baselines"), std::string::npos);
  o.baselines = "";
  EXPECT_NE(message(o).find("baselines"), std::string::npos);
  o.baselines = "0";
  EXPECT_NE(message(o).find("baselines"), std::string::npos);
  o = ConsistencyOptions();
  o.inlier_distance = std::nan("");
  EXPECT_NE(message(o).find("inlier_distance"), std::string::npos);
  o = ConsistencyOptions();
  o.pixel_stride = 0;
  EXPECT_NE(message(o).find("pixel_stride"), std::string::npos);
}

}  // namespace
}  // namespace nsl::eval
