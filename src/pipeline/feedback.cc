#include "nslslam/pipeline/feedback.h"

#include <cmath>

namespace nsl::pipeline {

void FeedbackLedger::AddMapKeyframe(int frame, const SE3& tracked_world_from_cam) {
  keyframes_.push_back({frame, Odometry(tracked_world_from_cam), tracked_world_from_cam});
}

std::optional<FeedbackLedger::Correction> FeedbackLedger::Take(
    const backend::KeyframeCorrections& corrections, int last_frame, const SE3& last_tracked) {
  if (corrections.version <= version_) return std::nullopt;
  version_ = corrections.version;
  Correction out;
  for (MapKeyframe& k : keyframes_) {
    const SE3 corrected = corrections.Corrected(k.frame, k.odometry);
    const SE3 change = k.world_from_cam.Inverse() * corrected;
    if (change.TranslationNorm() < min_m_ && change.AngleDeg() < min_deg_) continue;
    k.world_from_cam = corrected;
    out.keyframes.push_back({k.frame, corrected});
  }
  const SE3 odometry = Odometry(last_tracked);
  const SE3 world_from_odometry = corrections.Corrected(last_frame, odometry) * odometry.Inverse();
  out.new_world_from_old = world_from_odometry * odometry_from_world_;
  odometry_from_world_ = world_from_odometry.Inverse();
  return out;
}

}  // namespace nsl::pipeline
