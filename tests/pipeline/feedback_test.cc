#include "nslslam/pipeline/feedback.h"

#include <gtest/gtest.h>

#include "nslslam/io/config.h"
#include "test_util.h"

namespace nsl::pipeline {
namespace {

SE3 Walk(int i) {
  return SE3::Exp((Vec6() << 0, 0.01 * i, 0, 0.02 * i, 0, 0.003 * i * i).finished());
}

bool Near(const SE3& a, const SE3& b, double tol = 1e-9) {
  return (a.Inverse() * b).TranslationNorm() < tol && (a.Inverse() * b).AngleRad() < tol;
}

// The backend has keyframes at frames 0 and 10 and moves the one at 10 by `shift`: map keyframes
// from frame 10 on follow it, those before stay, and the tracker's world moves by the same
// shift; poses tracked in the moved world give the same odometry as before the correction.
TEST(FeedbackLedger, MapKeyframesAndTheTrackerFollowTheBackendAndOdometryStaysContinuous) {
  FeedbackLedger ledger(0.002, 0.1);
  for (int f : {0, 5, 10, 12}) ledger.AddMapKeyframe(f, Walk(f));
  const SE3 shift = SE3::Exp((Vec6() << 0.01, -0.02, 0.005, 0.05, -0.03, 0.02).finished());
  backend::KeyframeCorrections c;
  c.version = 1;
  c.frames = {0, 10};
  c.tracked = {Walk(0), Walk(10)};
  c.optimised = {Walk(0), shift * Walk(10)};
  const auto taken = ledger.Take(c, 14, Walk(14));
  ASSERT_TRUE(taken);
  ASSERT_EQ(taken->keyframes.size(), 2u);
  EXPECT_EQ(taken->keyframes[0].frame, 10);
  EXPECT_EQ(taken->keyframes[1].frame, 12);
  EXPECT_TRUE(Near(taken->keyframes[0].world_from_cam, shift * Walk(10)));
  EXPECT_TRUE(Near(taken->keyframes[1].world_from_cam, shift * Walk(12)));
  EXPECT_TRUE(Near(taken->new_world_from_old, shift));
  // The tracker goes on in the moved world; the backend sees the front end's own motion.
  for (int f : {14, 15, 20}) EXPECT_TRUE(Near(ledger.Odometry(shift * Walk(f)), Walk(f), 1e-9));
  // The same state again: nothing to take.
  EXPECT_FALSE(ledger.Take(c, 15, shift * Walk(15)));
  // A keyframe the map gets after the correction, at its tracked (moved-world) pose, and a second
  // solve that moves frame 10's keyframe back: the map keyframes before 10 still stay, those
  // after it lose the first shift, and so does the tracker's world.
  ledger.AddMapKeyframe(18, shift * Walk(18));
  c.version = 2;
  c.optimised = {Walk(0), Walk(10)};
  const auto back = ledger.Take(c, 20, shift * Walk(20));
  ASSERT_TRUE(back);
  ASSERT_EQ(back->keyframes.size(), 3u);
  EXPECT_EQ(back->keyframes[2].frame, 18);
  EXPECT_TRUE(Near(back->keyframes[2].world_from_cam, Walk(18), 1e-9));
  EXPECT_TRUE(Near(back->new_world_from_old, shift.Inverse(), 1e-9));
  EXPECT_TRUE(Near(ledger.Odometry(Walk(21)), Walk(21), 1e-9));
}

TEST(FeedbackLedger, KeyframesMovedLessThanTheThresholdsStay) {
  FeedbackLedger ledger(0.002, 0.1);
  ledger.AddMapKeyframe(3, Walk(3));
  backend::KeyframeCorrections c;
  c.version = 1;
  c.frames = {0};
  c.tracked = {Walk(0)};
  c.optimised = {SE3::Trans(0.001, 0, 0) * Walk(0)};  // 1 mm: below the 2 mm threshold
  const auto taken = ledger.Take(c, 4, Walk(4));
  ASSERT_TRUE(taken);
  EXPECT_TRUE(taken->keyframes.empty());
  EXPECT_TRUE(Near(taken->new_world_from_old, SE3::Trans(0.001, 0, 0), 1e-12));
}

// The choice has one configured home, the backend section, and the config edge accepts its
// names only.
TEST(FeedbackLedger, TheFeedbackChoiceIsConfiguredInTheBackendSection) {
  backend::BackendOptions configured;
  std::vector<config::Section> sections{config::MakeSection("backend", configured)};
  test::ExpectErrorContaining(
      [&] { config::ApplyOverride("backend.feedback=sideways", sections); },
      {"backend.feedback", "expected one of soft | hard | none", "'sideways'"});
  config::ApplyOverride("backend.feedback=none", sections);
  EXPECT_EQ(configured.feedback, Feedback::kNone);
  EXPECT_NE(config::DumpYaml(sections).find("feedback: none"), std::string::npos);
  configured.feedback_min_m = -1;
  test::ExpectErrorContaining([&] { configured.Validate(); }, {"feedback_min_m"});
}

}  // namespace
}  // namespace nsl::pipeline
