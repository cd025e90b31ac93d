#include "nslslam/pipeline/gsmap_target.h"

#include <algorithm>
#include <cmath>

#include "nslslam/core/error.h"
#include "nslslam/tracking/cloud.h"

namespace nsl::pipeline {

tracking::GaussianSet MapGaussians(const gsmap::GaussianMap& g, double eigen_floor,
                                   const std::vector<char>* select) {
  tracking::GaussianSet out;
  const gsmap::GaussianParams& p = g.params();
  for (size_t i = 0; i < p.size(); ++i) {
    if (select != nullptr && !(*select)[i]) continue;
    const gsmap::Vec4f& q = p.rotations[i];
    const Eigen::Quaternionf rot = Eigen::Quaternionf(q[0], q[1], q[2], q[3]).normalized();
    const gsmap::Vec3f scales = p.log_scales[i].array().exp();
    out.means.push_back(p.means[i]);
    out.covariances.push_back(
        tracking::NormalizedCovarianceFromScales(rot, scales, static_cast<float>(eigen_floor)));
    out.colors.push_back(p.colors[i]);
    out.scales.push_back(scales);
    out.rotations.push_back(rot);
    out.opacities.push_back(gsmap::Sigmoid(p.opacity_logits[i]));
  }
  return out;
}

GsMapTarget::GsMapTarget(const gsmap::MapOptions& map, const gsmap::MapperOptions& mapper,
                         const tracking::MapOptions& interim, int window, double eigen_floor,
                         ThreadPool* pool)
    : interim_(interim),
      window_(window),
      eigen_floor_(static_cast<float>(eigen_floor)),
      pool_(pool),
      optimized_(std::make_shared<tracking::MapSnapshot>()),
      snapshot_(std::make_shared<tracking::MapSnapshot>()) {
  interim_.Validate();
  Require(window >= 1, "tracking.keyframes.window must be at least 1");
  gsmap::MapOptions m = map;
  m.target_keyframes = window;
  mapper_ = std::make_unique<gsmap::Mapper>(
      m, mapper, [this](const gsmap::GaussianMap& g, uint64_t) { Build(g); });
}

void GsMapTarget::Build(const gsmap::GaussianMap& g) {
  // Mapper thread: the optimised Gaussians of the latest keyframes, built outside the lock.
  auto s = std::make_shared<tracking::MapSnapshot>();
  const auto& kfs = g.keyframes();
  const int first = std::max(0, static_cast<int>(kfs.size()) - window_);
  for (int k = first; k < static_cast<int>(kfs.size()); ++k) {
    s->keyframe_frames.push_back(kfs[static_cast<size_t>(k)].frame_index);
    s->keyframe_poses.push_back(kfs[static_cast<size_t>(k)].world_from_cam);
  }
  const std::vector<char> target = g.TargetSelection();
  s->gaussians = MapGaussians(g, eigen_floor_, &target);
  std::vector<int> integrated;
  integrated.reserve(kfs.size());
  for (const auto& kf : kfs) integrated.push_back(kf.frame_index);
  std::lock_guard<std::mutex> lock(mutex_);
  optimized_ = std::move(s);
  integrated_ = std::move(integrated);
  pending_.erase(std::remove_if(pending_.begin(), pending_.end(),
                                [&](const Pending& p) {
                                  return std::find(integrated_.begin(), integrated_.end(),
                                                   p.frame) != integrated_.end();
                                }),
                 pending_.end());
  PublishLocked();
}

void GsMapTarget::PublishLocked() {
  auto s = std::make_shared<tracking::MapSnapshot>();
  s->version = ++version_;
  const tracking::MapSnapshot& o = *optimized_;
  s->keyframe_frames = o.keyframe_frames;
  s->keyframe_poses = o.keyframe_poses;
  s->gaussians = o.gaussians;
  for (const Pending& p : pending_) {
    s->keyframe_frames.push_back(p.frame);
    s->keyframe_poses.push_back(p.world_from_cam);
    const tracking::GaussianSet& a = p.gaussians;
    tracking::GaussianSet& g = s->gaussians;
    g.means.insert(g.means.end(), a.means.begin(), a.means.end());
    g.covariances.insert(g.covariances.end(), a.covariances.begin(), a.covariances.end());
    g.colors.insert(g.colors.end(), a.colors.begin(), a.colors.end());
    g.scales.insert(g.scales.end(), a.scales.begin(), a.scales.end());
    g.rotations.insert(g.rotations.end(), a.rotations.begin(), a.rotations.end());
    g.opacities.insert(g.opacities.end(), a.opacities.begin(), a.opacities.end());
  }
  snapshot_ = std::move(s);
}

void GsMapTarget::AddKeyframe(int frame_index, const DepthImage& depth, const ImageRgb8& rgb,
                              const PinholeCamera& camera, const SE3& world_from_cam) {
  Require(world_from_cam.AllFinite(), "map target: pose of frame ", frame_index, " is not finite");
  // The interim Gaussians of this keyframe, on the caller's thread, before the mapper sees it.
  const tracking::PreparedCloud world = tracking::TransformCloud(
      tracking::PrepareDepthCloud(depth, &rgb, camera, interim_, pool_), world_from_cam);
  Pending p;
  p.frame = frame_index;
  p.world_from_cam = world_from_cam;
  for (size_t i = 0; i < world.size(); ++i) {
    p.gaussians.means.push_back(world.points[i]);
    p.gaussians.covariances.push_back(world.covariances[i]);
    p.gaussians.colors.push_back(i < world.colors.size() ? world.colors[i]
                                                         : tracking::Vec3f::Constant(0.5f));
    p.gaussians.scales.push_back(world.scales[i]);
    p.gaussians.rotations.push_back(world.rotations[i]);
    p.gaussians.opacities.push_back(0.9f);
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    pending_.push_back(std::move(p));
    // A mapper far behind: the snapshot holds at most `window` keyframes of interim Gaussians.
    if (static_cast<int>(pending_.size()) > window_) pending_.erase(pending_.begin());
    PublishLocked();
  }
  mapper_->PushKeyframe({frame_index, rgb, depth, camera, world_from_cam});
}

std::shared_ptr<const tracking::MapSnapshot> GsMapTarget::Snapshot() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return snapshot_;
}

uint64_t GsMapTarget::Version() const { return Snapshot()->version; }

int GsMapTarget::pending_keyframes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return static_cast<int>(pending_.size());
}

void GsMapTarget::Finish() { mapper_->Finish(); }

}  // namespace nsl::pipeline
